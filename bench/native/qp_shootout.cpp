// bench only (bench/native/CMakeLists.txt): ProxQP dense and qpOASES, each library call timed in C++.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <proxsuite/proxqp/dense/dense.hpp>
#include <qpOASES.hpp>

namespace nb = nanobind;
using namespace nb::literals;

namespace {
using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using MapM = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using MapV = Eigen::Map<const Eigen::VectorXd>;
using Clock = std::chrono::steady_clock;

Out1 copy(const double* data, std::size_t n) {
  double* out = new double[n];
  std::copy(data, data + n, out);
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return Out1(out, {n}, owner);
}

// ProxQP dense with the settings of leadthrough.qp.backends.ProxqpBackend: one QP object per shape,
// init (fresh preconditioner) + solve on every call, warm (x, y, z) or the equality-constrained guess
class ProxqpDense {
 public:
  ProxqpDense(int n, int n_eq, int n_in) : qp_(n, n_eq, n_in, false) {
    auto& s = qp_.settings;
    s.eps_abs = 1e-9;
    s.eps_rel = 0.0;
    s.max_iter = 1000;
    s.check_duality_gap = true;
    s.eps_duality_gap_abs = 1e-9;
    s.eps_duality_gap_rel = 0.0;
    s.eps_primal_inf = 1e-8;
    s.eps_dual_inf = 1e-8;
    s.verbose = false;
  }
  // (x, y, z, status, iterations, seconds of init + solve)
  nb::tuple solve(In2 H, In1 g, std::optional<In2> Ae, std::optional<In1> be, In2 C, In1 l, In1 u,
                  std::optional<In1> x0, std::optional<In1> y0, std::optional<In1> z0) {
    const int n = (int)g.shape(0), n_in = (int)C.shape(0);
    const int n_eq = Ae ? (int)Ae->shape(0) : 0;
    Eigen::MatrixXd Hm = MapM(H.data(), n, n), Cm = MapM(C.data(), n_in, n);
    Eigen::VectorXd gv = MapV(g.data(), n), lv = MapV(l.data(), n_in), uv = MapV(u.data(), n_in);
    std::optional<Eigen::MatrixXd> Aem;
    std::optional<Eigen::VectorXd> bev;
    if (n_eq) {
      Aem = MapM(Ae->data(), n_eq, n);
      bev = MapV(be->data(), n_eq);
    }
    using proxsuite::proxqp::InitialGuessStatus;
    const bool warm = x0.has_value();
    Eigen::VectorXd xw, yw, zw;
    if (warm) {
      xw = MapV(x0->data(), n);
      yw = MapV(y0->data(), n_eq);
      zw = MapV(z0->data(), n_in);
    }
    qp_.settings.initial_guess = warm ? InitialGuessStatus::WARM_START
                                      : InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
    const auto t0 = Clock::now();
    qp_.init(Hm, gv, Aem, bev, Cm, lv, uv);
    if (warm)
      qp_.solve(xw, yw, zw);
    else
      qp_.solve();
    const auto t1 = Clock::now();
    const auto& r = qp_.results;
    return nb::make_tuple(copy(r.x.data(), n), copy(r.y.data(), n_eq), copy(r.z.data(), n_in), (int)r.info.status,
                          (int)r.info.iter, std::chrono::duration<double>(t1 - t0).count());
  }

 private:
  proxsuite::proxqp::dense::QP<double> qp_;
};

// qpOASES SQProblem (dense, qpOASES' default options, no printing), as CasADi's conic
// "qpoases" runs it: init on the first call, hotstart (new H, A, g and limits) after; nWSR
// 5 (n + m) per call (CasADi's max_nWSR default). Infinite limits become +-1e20 (qpOASES' INFTY).
class Qpoases {
 public:
  Qpoases(int n, int m) : n_(n), m_(m), bl_(n + m), bu_(n + m) { fresh(); }
  // (x, ok, return value, iterations (working-set changes), seconds of init / hotstart)
  nb::tuple solve(In2 H, In1 g, In2 A, In1 bl, In1 bu) {
    for (int i = 0; i < n_ + m_; ++i) {
      bl_[i] = std::isinf(bl.data()[i]) ? (bl.data()[i] < 0 ? -qpOASES::INFTY : qpOASES::INFTY) : bl.data()[i];
      bu_[i] = std::isinf(bu.data()[i]) ? (bu.data()[i] < 0 ? -qpOASES::INFTY : qpOASES::INFTY) : bu.data()[i];
    }
    const double* Ad = m_ ? A.data() : nullptr;
    qpOASES::int_t nwsr = 5 * (n_ + m_);
    const auto t0 = Clock::now();
    qpOASES::returnValue rv =
        initialised_ ? qp_->hotstart(H.data(), g.data(), Ad, bl_.data(), bu_.data(), bl_.data() + n_, bu_.data() + n_, nwsr)
                     : qp_->init(H.data(), g.data(), Ad, bl_.data(), bu_.data(), bl_.data() + n_, bu_.data() + n_, nwsr);
    const auto t1 = Clock::now();
    const bool ok = rv == qpOASES::SUCCESSFUL_RETURN;
    std::vector<double> x(n_);
    qp_->getPrimalSolution(x.data());
    if (ok)
      initialised_ = true;
    else
      fresh();  // a failed qpOASES object cannot hot-start: the next call initialises a new one
    return nb::make_tuple(copy(x.data(), n_), ok, (int)rv, (int)nwsr, std::chrono::duration<double>(t1 - t0).count());
  }

 private:
  void fresh() {
    qp_ = std::make_unique<qpOASES::SQProblem>(n_, m_);
    qpOASES::Options options;  // qpOASES' defaults
    options.printLevel = qpOASES::PL_NONE;
    qp_->setOptions(options);
    initialised_ = false;
  }
  int n_, m_;
  std::vector<double> bl_, bu_;
  std::unique_ptr<qpOASES::SQProblem> qp_;
  bool initialised_ = false;
};
}  // namespace

NB_MODULE(_qp_shootout, m) {
  nb::class_<ProxqpDense>(m, "ProxqpDense")
      .def(nb::init<int, int, int>(), "n"_a, "n_eq"_a, "n_in"_a)
      .def("solve", &ProxqpDense::solve, "H"_a, "g"_a, "Ae"_a.none(), "be"_a.none(), "C"_a, "l"_a, "u"_a,
           "x0"_a.none(), "y0"_a.none(), "z0"_a.none());
  nb::class_<Qpoases>(m, "Qpoases")
      .def(nb::init<int, int>(), "n"_a, "m"_a)
      .def("solve", &Qpoases::solve, "H"_a, "g"_a, "A"_a, "bl"_a, "bu"_a);
}
