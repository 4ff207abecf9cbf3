// The numpy arrays the bindings take (read in place, C order) and return (views of C++ storage).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <stdexcept>
#include <string>

namespace leadthrough::arrays {
namespace nb = nanobind;
using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;  // a vector, read
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;  // a matrix, read
using Out = nb::ndarray<nb::numpy, double>;                                         // a view, any shape
using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

// a binding's argument check: ValueError(what) in Python when not ok
inline void need(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}
}  // namespace leadthrough::arrays
