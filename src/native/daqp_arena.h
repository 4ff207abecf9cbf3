/* Force-included into DAQP's C files (cmake/daqp.cmake): their malloc, calloc and free go to
 * the arena of the DaqpBackend in progress (qp.cpp), so the DAQP workspace the backend sets up
 * once (its constructor), and anything an attempt might allocate on top of it, lives in memory
 * the backend allocated once. Outside a backend's setup or attempt, or should an arena run out,
 * they fall back to the C library (the allocation counter then sees it). */
#ifndef LEADTHROUGH_DAQP_ARENA_H
#define LEADTHROUGH_DAQP_ARENA_H
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#ifdef __cplusplus
extern "C" {
#endif
void* leadthrough_daqp_malloc(size_t size);
void* leadthrough_daqp_calloc(size_t count, size_t size);
void leadthrough_daqp_free(void* ptr);
#ifdef __cplusplus
}
#endif
#ifndef LEADTHROUGH_DAQP_ARENA_IMPL
#define malloc(size) leadthrough_daqp_malloc(size)
#define calloc(count, size) leadthrough_daqp_calloc(count, size)
#define free(ptr) leadthrough_daqp_free(ptr)
#endif
#endif
