// SafetyConstraints of leadthrough/motion/safety_rows.py: the obstacle rows (19) -> (26f).
#include "safety_rows.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kTakeoverHold = 0.8;  // TAKEOVER_HOLD (motion/safety_rows.py)
constexpr double kTakeoverFree = 1e-4;  // [m] TAKEOVER_FREE (motion/safety_rows.py)
inline Eigen::Vector3d cross(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {  // as _cross
  return Eigen::Vector3d(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}
}  // namespace

SafetyConstraints::SafetyConstraints(const Robot& robot, bool damper, bool capsules, double clearance,
                                     double braking_time, double dt, double margin, double activation,
                                     double gjk_tolerance, double support_band, double support_below)
    : query(activation, gjk_tolerance, damper, capsules),
      n(robot.n),
      min_distance(kInf),
      robot_(robot),
      data_(robot.model),
      config_(Eigen::VectorXd::Zero(robot.model.nq)),
      damper_(damper),
      capsules_(capsules),
      clearance_(clearance),
      braking_time_(braking_time),
      dt_(dt),
      margin_(margin),
      clear_(clearance + margin),
      support_band_(support_band),
      support_below_(support_below) {}

void SafetyConstraints::add_body(LinkBody body, int frame_a, int frame_b) {
  query.add_body(std::move(body));
  frame_a_.push_back(frame_a);
  frame_b_.push_back(frame_b);
}

void SafetyConstraints::finish(int rows) {
  query.finish();
  const int k = query.k, m = query.m;
  max_rows = rows;
  A = RowMat::Zero(rows, n);
  b = Eigen::VectorXd::Zero(rows);
  distance = room = depth = Eigen::VectorXd::Zero(rows);
  link = obstacle = VecI::Zero(rows);
  vertex = end = VecI::Constant(rows, -1);
  support_ = RowMat::Zero(k, n);
  const auto& model = robot_.model;
  for (int i = 0; i < k; ++i)  // the joints that move body i: the support of its joint
    for (std::size_t s = 1; s < model.supports[query.bodies[i].joint].size(); ++s)
      support_(i, model.joints[model.supports[query.bodies[i].joint][s]].idx_v()) = 1.0;
  sel_.assign(k * m, 0);
  frame_jacobian_ = Mat6X::Zero(6, n);
  seg_jacobian_.assign(2 * k, Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, n));
  segment_ = RowMat3::Zero(2 * k, 3);
  const int point_rows_max = k * m * (2 + DistanceQuery::kSupportPoints);  // + the leading vertex
  points_ = normals_ = RowMat3::Zero(point_rows_max, 3);
  heights_ = own_ = Eigen::VectorXd::Zero(point_rows_max);
  row_body_.assign(point_rows_max, 0);
  row_end_.assign(point_rows_max, -1);
  c_ = cdot_ = Eigen::VectorXd::Zero(n);
}

int SafetyConstraints::update(const double* q, const double* qd) {
  double total = 0.0, total_qd = 0.0;
  for (int j = 0; j < n; ++j) {
    total += q[j] * q[j];
    total_qd += qd[j] * qd[j];
  }
  count = 0;
  if (!std::isfinite(total + total_qd)) {
    ok = false;
    min_distance = std::numeric_limits<double>::quiet_NaN();
    return 0;
  }
  ok = true;
  const auto& model = robot_.model;
  robot_.configuration(q, config_);
  const Eigen::Map<const Eigen::VectorXd> v(qd, n);
  if (damper_)  // the rows need J̇ too (data.dJ)
    pinocchio::computeJointJacobiansTimeVariation(model, data_, PinArg(config_), PinArg(v));
  else
    pinocchio::computeJointJacobians(model, data_, PinArg(config_));
  query.compute_from_kinematics(data_);
  min_distance = kInf;
  if (query.count == 0) return 0;
  for (int f = 0; f < query.distance.size(); ++f) {  // numpy's min: NaN wins
    const double d = query.distance[f];
    if (std::isnan(d)) {
      min_distance = d;
      break;
    }
    min_distance = std::min(min_distance, d);
  }
  const int P = select_pairs();
  if (P == 0) return 0;
  if (!capsules_) {  // _damper_convex
    const int m = query.m;
    for (int r = 0; r < P; ++r) {
      const int f = sel_[r];
      points_.row(r) = query.link_point.row(f);
      normals_.row(r) = query.normal.row(f);
      heights_[r] = query.distance[f];
      row_body_[r] = f / m;
      obstacle[r] = f % m;
      distance[r] = heights_[r];
    }
    int row = P;
    for (int r = 0; r < P; ++r) {  // pairs about to bind: their near vertices too
      if (!(heights_[r] < support_below_)) continue;
      int got = query.support_points(sel_[r], support_band_, points_.row(row).data(), heights_.data() + row);
      got += leading_vertex(sel_[r], r, row + got, qd);
      for (int e = row; e < row + got; ++e) {
        normals_.row(e) = normals_.row(r);
        row_body_[e] = row_body_[r];
        obstacle[e] = obstacle[r];
        distance[e] = distance[r];
      }
      row += got;
    }
    // every row's held room is bounded by its room to the clearance itself (_damper_convex)
    for (int r = 0; r < row; ++r) own_[r] = heights_[r] + margin_;
    point_rows(row, qd);
    return count = row;
  }
  if (damper_) return count = damper_rows(P, qd);
  fill_segments();
  return count = vertex_rows(P, qd);
}

int SafetyConstraints::select_pairs() {
  int P = 0;
  for (int f = 0; f < query.distance.size(); ++f)
    if (query.distance[f] <= query.activation_distance) sel_[P++] = f;
  return P;
}

int SafetyConstraints::damper_rows(int P, const double* qd) {
  // one row per near pair at the witness's segment point a + s (b - a) = link_point - radius n
  const int m = query.m;
  for (int r = 0; r < P; ++r) {
    const int f = sel_[r], i = f / m;
    normals_.row(r) = query.normal.row(f);
    points_.row(r) = query.link_point.row(f) - normals_.row(r) * query.bodies[i].radius;
    heights_[r] = query.distance[f];
    row_body_[r] = i;
    obstacle[r] = f - i * m;
    distance[r] = heights_[r];
    row_end_[r] = -1;
  }
  // the segment ends that are not the witness, whose height above the obstacle's supporting
  // plane h = d + n . (p_w - e) is within the activation distance (safety_rows.py: _damper)
  int row = P;
  for (int r = 0; r < P; ++r) {
    const int i = row_body_[r];
    const double s = query.s[sel_[r]];
    const Eigen::Vector3d centre = query.placements[i].translation();
    const Eigen::Vector3d axis = query.placements[i].rotation().col(2);
    const double half = query.bodies[i].half_length, d = heights_[r];
    for (int e = 0; e < 2; ++e) {
      if (s == (e == 0 ? 0.0 : 1.0)) continue;   // the witness itself
      const double sign = e == 0 ? -1.0 : 1.0;
      Eigen::Vector3d end;
      for (int c = 0; c < 3; ++c) end[c] = axis[c] * (sign * half) + centre[c];   // a = c - half z, b = c + half z
      double dot = 0.0;
      for (int c = 0; c < 3; ++c) dot += normals_(r, c) * (points_(r, c) - end[c]);
      const double h = d + dot;
      if (!(h <= query.activation_distance)) continue;
      points_.row(row) = end.transpose();
      normals_.row(row) = normals_.row(r);
      heights_[row] = h;
      row_body_[row] = i;
      obstacle[row] = obstacle[r];
      distance[row] = d;
      row_end_[row] = e;
      ++row;
    }
  }
  own_.head(row) = heights_.head(row);
  point_rows(row, qd);
  for (int r = 0; r < row; ++r) end[r] = row_end_[r];
  return row;
}

int SafetyConstraints::leading_vertex(int pair, int r, int row, const double* qd) {
  // SafetyConstraints._leading_vertex: the row at the body's vertex outside the support band
  // whose own damper has the least slack h - clear - T_s n . v_p, if that is within the band and
  // below the witness's; the vertex farthest along g = n + T_s n x omega
  const Mat6X& J = data_.J;
  const int body = row_body_[r];
  Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();  // (v_o, omega) of the body
  for (int j = 0; j < n; ++j) twist += (support_(body, j) * qd[j]) * J.col(j);
  const Eigen::Vector3d nr = normals_.row(r).transpose();
  const Eigen::Vector3d w = twist.tail<3>();
  const Eigen::Vector3d nw = cross(nr, w);  // n x omega
  Eigen::Vector3d g;
  for (int c = 0; c < 3; ++c) g[c] = nw[c] * braking_time_ + nr[c];
  double* point = points_.row(row).data();
  if (query.leading_point(pair, g.data(), support_band_, point, heights_.data() + row) < 0) return 0;
  // slacks h - clear - T_s n . v_p, n . v_p = n . v_o + p . (n x omega), of the vertex and the witness
  const double nwx = nw[0], nwy = nw[1], nwz = nw[2];
  const double along = nr[0] * twist[0] + nr[1] * twist[1] + nr[2] * twist[2];
  const double slack =
      heights_[row] - clear_ - braking_time_ * (along + point[0] * nwx + point[1] * nwy + point[2] * nwz);
  const double witness = heights_[r] - clear_ -
                         braking_time_ * (along + points_(r, 0) * nwx + points_(r, 1) * nwy + points_(r, 2) * nwz);
  return slack <= support_band_ && slack < witness ? 1 : 0;
}

void SafetyConstraints::point_rows(int P, const double* qd) {
  // A = dt T_s (c + dt ċ), b = room - T_s (c + dt ċ) qd_k with c = n . J_v + (p x n) . J_w and
  // ċ = n . J̇_v + (p x n) . J̇_w + (v_p x n) . J_w (see SafetyConstraints._point_rows)
  const Mat6X& J = data_.J;
  const Mat6X& dJ = data_.dJ;
  for (int r = 0; r < P; ++r) {
    const Eigen::Vector3d p = points_.row(r).transpose(), nr = normals_.row(r).transpose();
    const int body = row_body_[r];
    const Eigen::Vector3d pn = cross(p, nr);
    Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();  // (v_o, omega) of the body
    for (int j = 0; j < n; ++j) twist += (support_(body, j) * qd[j]) * J.col(j);
    const Eigen::Vector3d vp = cross(twist.tail<3>(), p) + twist.head<3>();
    const Eigen::Vector3d vn = cross(vp, nr);
    double cq = 0.0;
    for (int j = 0; j < n; ++j) {
      double c = nr[0] * J(0, j) + nr[1] * J(1, j) + nr[2] * J(2, j);
      c += pn[0] * J(3, j) + pn[1] * J(4, j) + pn[2] * J(5, j);
      double cdot = nr[0] * dJ(0, j) + nr[1] * dJ(1, j) + nr[2] * dJ(2, j);
      cdot += pn[0] * dJ(3, j) + pn[1] * dJ(4, j) + pn[2] * dJ(5, j);
      cdot += vn[0] * J(3, j) + vn[1] * J(4, j) + vn[2] * J(5, j);
      cdot *= dt_;
      c += cdot;
      c *= support_(body, j);
      c *= braking_time_;
      cq += c * qd[j];
      A(r, j) = c * dt_;
    }
    const double d = clear_ - heights_[r];
    const double room0 = std::max(-d, 0.0);
    depth[r] = std::max(d, 0.0);
    // a convex body's row that just took over keeps kTakeoverHold of its excess, within its room
    // to the clearance itself (own_ = h + margin; capsules: own_ = h, unchanged)
    const double held = std::max(cq - room0 - kTakeoverFree, 0.0) * kTakeoverHold + room0;
    room[r] = std::min(held, std::max(own_[r] - clear_, 0.0));
    b[r] = room[r] - cq;
    link[r] = body;
    vertex[r] = -1;
    end[r] = -1;
  }
}

void SafetyConstraints::fill_segments() {
  // end points and end-point Jacobians (base-aligned, linear part) of the capsules with rows
  const auto& model = robot_.model;
  const int m = query.m;
  int last = -1;
  for (int r = 0; r < query.k * m; ++r) {
    if (!(query.distance[r] <= query.activation_distance)) continue;
    const int i = r / m;
    if (i == last) continue;
    last = i;
    for (int e = 0; e < 2; ++e) {
      const int frame = e == 0 ? frame_a_[i] : frame_b_[i];
      frame_jacobian_.setZero();
      pinocchio::getFrameJacobian(model, data_, pinocchio::FrameIndex(frame), pinocchio::LOCAL_WORLD_ALIGNED, frame_jacobian_);
      seg_jacobian_[2 * i + e] = frame_jacobian_.topRows<3>();
      segment_.row(2 * i + e) = data_.oMf[frame].translation().transpose();
    }
  }
}

int SafetyConstraints::vertex_rows(int P, const double* qd) {
  // per obstacle, per pair, per end, per vertex: T_s (V - r_e) . v_e <= d max(0, d - Delta'),
  // divided by max(d, Delta') (see the module of safety_rows.py)
  const int m = query.m;
  int row = 0;
  for (int j = 0; j < m; ++j) {
    const RowMat3& V = query.obstacles[j].vertices;
    const int p = static_cast<int>(V.rows());
    for (int r = 0; r < P; ++r) {
      const int f = sel_[r];
      if (f % m != j) continue;
      const int i = f / m;
      const double dj = query.distance[f];
      const double rho = query.bodies[i].radius;
      const double dseg = std::max(dj + rho, 0.0);  // segment-obstacle distance
      const double clear = clear_ + rho;            // Delta'
      const double factor = braking_time_ / std::max(dseg, clear);
      const double rhs = std::max(dseg - clear, 0.0), dep = std::max(clear - dseg, 0.0);
      for (int e = 0; e < 2; ++e) {
        const auto& Je = seg_jacobian_[2 * i + e];
        const Eigen::Vector3d re = segment_.row(2 * i + e).transpose();
        for (int vtx = 0; vtx < p; ++vtx, ++row) {
          double cq = 0.0;
          for (int c = 0; c < n; ++c) {
            const double vj = V(vtx, 0) * Je(0, c) + V(vtx, 1) * Je(1, c) + V(vtx, 2) * Je(2, c);
            const double rj = re[0] * Je(0, c) + re[1] * Je(1, c) + re[2] * Je(2, c);
            const double a = (vj - rj) * factor;
            cq += a * qd[c];
            A(row, c) = a * dt_;
          }
          room[row] = rhs;
          depth[row] = dep;
          b[row] = rhs - cq;
          link[row] = i;
          obstacle[row] = j;
          vertex[row] = vtx;
          end[row] = e;
          distance[row] = dj;
        }
      }
    }
  }
  return row;
}

}  // namespace leadthrough
