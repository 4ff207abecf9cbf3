// bench only: the core's DAQP backend (src/native/qp.cpp, with its arena) replaying the recorded
// QPs of the shoot-out as warm-started streams, outside Python, so that a profiler sees DAQP's
// own split (docs/decisions.md, "The QP goal of 5x: DAQP's floor on these QPs"). Input: the
// binary file bench/daqp_floor.py writes. Output: median / p99 / max of the per-problem minimum
// over the repeats, overall and per stream (experiment x {motion, redundancy}).
#include "qp.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <vector>

using leadthrough::DaqpBackend;
using leadthrough::QPSolution;
using leadthrough::QPView;

struct Recorded {
  int stream, n, m;
  std::vector<double> H, g, A, bl, bu;
};

static void print_times(const char* label, std::vector<double> t) {
  std::sort(t.begin(), t.end());
  std::printf("%s: %zu QPs, median %.3f us, p99 %.3f us, max %.3f us\n", label, t.size(), t[t.size() / 2] * 1e6,
              t[t.size() * 99 / 100] * 1e6, t.back() * 1e6);
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: daqp_floor QPS.bin [REPEATS]\n");
    return 2;
  }
  FILE* f = std::fopen(argv[1], "rb");
  if (f == nullptr) {
    std::fprintf(stderr, "daqp_floor: cannot open %s\n", argv[1]);
    return 2;
  }
  std::vector<Recorded> qps;
  int head[3];
  while (std::fread(head, sizeof(int), 3, f) == 3) {
    Recorded r{head[0], head[1], head[2], {}, {}, {}, {}, {}};
    const std::size_t n = r.n, m = r.m;
    r.H.resize(n * n), r.g.resize(n), r.A.resize(m * n), r.bl.resize(n + m), r.bu.resize(n + m);
    bool ok = std::fread(r.H.data(), 8, n * n, f) == n * n && std::fread(r.g.data(), 8, n, f) == n &&
              std::fread(r.A.data(), 8, m * n, f) == m * n && std::fread(r.bl.data(), 8, n + m, f) == n + m &&
              std::fread(r.bu.data(), 8, n + m, f) == n + m;
    if (!ok) {
      std::fprintf(stderr, "daqp_floor: %s is truncated\n", argv[1]);
      return 2;
    }
    qps.push_back(std::move(r));
  }
  std::fclose(f);
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 5;
  std::vector<double> best(qps.size(), 1e9);
  int failed = 0;
  for (int rep = 0; rep < repeats; ++rep) {
    std::map<int, std::unique_ptr<DaqpBackend>> backends;
    std::map<int, std::unique_ptr<QPSolution>> previous, current;
    for (std::size_t i = 0; i < qps.size(); ++i) {
      const Recorded& r = qps[i];
      auto& backend = backends[r.stream];
      if (!backend) {
        backend = std::make_unique<DaqpBackend>(r.n, 64);
        backend->verify = false;  // as the shoot-out times it
        previous[r.stream] = std::make_unique<QPSolution>(r.n, 64);
        current[r.stream] = std::make_unique<QPSolution>(r.n, 64);
      }
      const QPView view{r.n, r.m, r.H.data(), r.g.data(), r.A.data(), r.bl.data(), r.bu.data()};
      QPSolution& warm = *previous[r.stream];
      QPSolution& out = *current[r.stream];
      // the backends' warm-start rule: the previous OPTIMAL answer of the same size, else cold
      backend->attempt(view, warm.ok() && warm.m == r.m ? warm.dual.data() : nullptr, out);
      if (rep == 0 && !out.ok()) ++failed;
      best[i] = std::min(best[i], out.solve_time);
      std::swap(previous[r.stream], current[r.stream]);
    }
  }
  std::printf("failed: %d\n", failed);
  print_times("all", best);
  std::map<int, std::vector<double>> by_stream;
  for (std::size_t i = 0; i < qps.size(); ++i) by_stream[qps[i].stream].push_back(best[i]);
  for (auto& [stream, times] : by_stream) {
    char label[32];
    std::snprintf(label, sizeof label, "stream %d", stream);
    print_times(label, times);
  }
  return 0;
}
