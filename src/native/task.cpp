#include "task.hpp"

#if __has_include(<pinocchio/spatial.hpp>)
#include <pinocchio/spatial.hpp>          // Pinocchio 4
#else
#include <pinocchio/spatial/explog.hpp>   // Pinocchio 3
#endif

namespace leadthrough {

namespace {
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMap3 = Eigen::Map<const RowMat3>;
using Vec6Map = Eigen::Map<Eigen::Matrix<double, 6, 1>>;

// log3(R_target R^T) into e[3:] (the base-frame orientation error)
void orientation_error(const Eigen::Matrix3d& R_target, const double* rotation, double* e) {
  const Eigen::Matrix3d D = R_target * RowMap3(rotation).transpose();
  const Eigen::Vector3d w = pinocchio::log3(D);
  e[3] = w[0];
  e[4] = w[1];
  e[5] = w[2];
}
}  // namespace

AxisTask::AxisTask() = default;

void AxisTask::start(const double* p0_, const double* R0_, int axis_, bool rotational_) {
  p0 = Eigen::Map<const Eigen::Vector3d>(p0_);
  R0 = RowMap3(R0_);
  axis = axis_;
  rotational = rotational_;
  active = true;
}

void AxisTask::hold(const double* p, const double* R) {
  p0 = Eigen::Map<const Eigen::Vector3d>(p);
  R0 = RowMap3(R);
  active = false;
}

void AxisTask::fill(const double* position, const double* rotation, const double* twist, const TaskArrays& t,
                    double sigma, double sigma_dot) const {
  Vec6Map gamma(t.gamma), e(t.error), error_dot(t.error_dot);
  gamma.setZero();
  Vec6Map(t.feedforward).setZero();
  for (int k = 0; k < 3; ++k) e[k] = p0[k] - position[k];
  if (!active) {
    orientation_error(R0, rotation, t.error);
    for (int k = 0; k < 6; ++k) error_dot[k] = -twist[k];
    return;
  }
  const int i = axis;
  if (rotational) {
    gamma[3 + i] = 1.0;
    Eigen::Vector3d axis_angle;
    for (int k = 0; k < 3; ++k) axis_angle[k] = sigma * (k == i ? 1.0 : 0.0);
    const Eigen::Matrix3d R_target = pinocchio::exp3(axis_angle) * R0;
    orientation_error(R_target, rotation, t.error);
  } else {
    gamma[i] = 1.0;
    e[i] += sigma;   // p_target = p0 + sigma e_axis (removed by the projection anyway)
    orientation_error(R0, rotation, t.error);
  }
  for (int k = 0; k < 6; ++k) error_dot[k] = gamma[k] * sigma_dot - twist[k];
}

void fill_pose_task(const double* position, const double* rotation, const double* twist, const TaskArrays& t,
                    const double* p_ref, const double* R_ref, const double* twist_ref, const double* accel_ref) {
  Vec6Map(t.gamma).setZero();
  for (int k = 0; k < 3; ++k) t.error[k] = p_ref[k] - position[k];
  orientation_error(Eigen::Matrix3d(RowMap3(R_ref)), rotation, t.error);
  for (int k = 0; k < 6; ++k) {
    t.error_dot[k] = twist_ref[k] - twist[k];
    t.feedforward[k] = accel_ref[k];
  }
}

}  // namespace leadthrough
