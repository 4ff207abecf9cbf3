// Python's and numpy's rules for max and min, which the core follows so that it computes what
// the Python blocks compute (NaN handling and which argument wins a tie).
#pragma once

#include <cmath>

namespace leadthrough {

// numpy's maximum and minimum: a NaN in either argument gives NaN
inline double np_max(double a, double b) { return std::isnan(a) || std::isnan(b) ? std::nan("") : (a >= b ? a : b); }
inline double np_min(double a, double b) { return std::isnan(a) || std::isnan(b) ? std::nan("") : (a <= b ? a : b); }
// Python's max(a, b) and min(a, b): the first argument unless the second is strictly better
inline double py_max(double a, double b) { return b > a ? b : a; }
inline double py_min(double a, double b) { return b < a ? b : a; }

}  // namespace leadthrough
