// DistanceQuery of leadthrough/motion/distances.py: pre-filter, coal distances, witnesses.
#include "distances.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
// the directions in the supporting plane along which support_points picks the extreme vertices
constexpr double kTangentDirections[4][2] = {{1.0, 1.0}, {-1.0, -1.0}, {1.0, -1.0}, {-1.0, 1.0}};

coal::Transform3s to_coal(const pinocchio::SE3& M) { return coal::Transform3s(M.rotation(), M.translation()); }
}  // namespace

DistanceQuery::DistanceQuery(double activation, double gjk_tolerance, bool witnesses_, bool capsules_)
    : activation_distance(activation), witnesses(witnesses_), capsules(capsules_), tolerance_(gjk_tolerance) {}

void DistanceQuery::add_body(LinkBody body) { bodies.push_back(std::move(body)); }

void DistanceQuery::add_obstacle(ObstacleShape obstacle) { obstacles.push_back(std::move(obstacle)); }

void DistanceQuery::finish() {
  k = static_cast<int>(bodies.size());
  m = static_cast<int>(obstacles.size());
  const int K = k * m;
  distance = Eigen::VectorXd::Constant(K, kInf);
  sq = Eigen::VectorXd::Zero(K);
  s = Eigen::VectorXd::Zero(K);
  link_point = RowMat3::Zero(K, 3);
  normal = RowMat3::Zero(K, 3);
  computed.assign(K, 0);
  pairs.setZero(K, 2);
  placements.assign(k, pinocchio::SE3::Identity());
  centers_ = RowMat3::Zero(k, 3);
  // pair computed <=> dist(c_body, box_obstacle)^2 <= (activation + R_body)^2
  threshold_sq_.resize(k);
  box_threshold_sq_.resize(k);
  for (int i = 0; i < k; ++i) {
    const double t = activation_distance + bodies[i].bound;
    threshold_sq_[i] = t * t;
    // the vertices' box about the shape frame's origin (the middle of their bounding box); a
    // body without vertices gets the cube about its bounding sphere (never tighter than it)
    LinkBody& body = bodies[i];
    if (body.vertices.rows() > 0)
      body.half_extents = body.vertices.cwiseAbs().colwise().maxCoeff().transpose();
    else
      body.half_extents.setConstant(body.bound);
    // the box bound is at most dist(c_body, box_obstacle) - min(half extents) (a ball of that
    // radius about the centre is inside the body's box): below this it cannot exceed the
    // activation distance and is not evaluated
    const double tb = activation_distance + body.half_extents.minCoeff();
    box_threshold_sq_[i] = tb * tb;
    // support_points' tangent basis: the axes by decreasing half extent, ties to the lower axis
    int order[3] = {0, 1, 2};
    std::stable_sort(order, order + 3, [&](int a, int b) { return body.half_extents[a] > body.half_extents[b]; });
    body.tangent_axes[0] = order[0];
    body.tangent_axes[1] = order[1];
  }
  functors_.clear();
  functors_.reserve(K);
  requests_.assign(K, coal::DistanceRequest(true));  // as Pinocchio's GeometryData
  results_.assign(K, coal::DistanceResult());
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < m; ++j) functors_.emplace_back(bodies[i].shape.get(), obstacles[j].geometry.get());
  for (auto& request : requests_) {
    request.enable_cached_gjk_guess = true;
    request.gjk_tolerance = tolerance_;
    request.epa_tolerance = tolerance_;
    request.enable_signed_distance = true;
  }
  world_.clear();
  heights_.clear();
  std::size_t most = 0;
  for (const auto& body : bodies) {
    world_.emplace_back(RowMat3::Zero(body.vertices.rows(), 3));
    heights_.emplace_back(Eigen::VectorXd::Zero(body.vertices.rows()));
    most = std::max<std::size_t>(most, body.vertices.rows());
  }
  near_.assign(most, 0);
}

void DistanceQuery::compute_from_kinematics(const pinocchio::Data& data) {
  for (int i = 0; i < k; ++i) {  // updateGeometryPlacements
    const LinkBody& body = bodies[i];
    placements[i] = body.joint > 0 ? data.oMi[body.joint] * body.placement : body.placement;
  }
  evaluate();
}

void DistanceQuery::evaluate() {
  distance.setConstant(kInf);
  count = 0;
  if (k == 0 || m == 0) return;
  for (int i = 0; i < k; ++i) centers_.row(i) = placements[i].translation().transpose();
  // pre-filter: the body's bounding sphere against the obstacle's bounding box
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < m; ++j) {
      const ObstacleShape& o = obstacles[j];
      const Eigen::Vector3d diff = centers_.row(i).transpose() - o.box_center;
      double total = 0.0;
      for (int c = 0; c < 3; ++c) {
        double local = diff[0] * o.box_rotation(0, c) + diff[1] * o.box_rotation(1, c) + diff[2] * o.box_rotation(2, c);
        local = std::abs(local) - o.box_half[c];
        local = std::max(local, 0.0);
        total += local * local;
      }
      const int f = i * m + j;
      sq[f] = total;
      computed[f] = total <= threshold_sq_[i] &&
                    (capsules || !(total > box_threshold_sq_[i] && box_separation(i, j) > activation_distance));
    }
  }
  const double act = witnesses ? activation_distance : -kInf;
  int last = -1;
  Eigen::Vector3d c, z;
  double half = 0.0, inv_len = 0.0;
  for (int f = 0; f < k * m; ++f) {
    if (!computed[f]) continue;
    const int i = f / m, j = f - (f / m) * m;
    pairs(count, 0) = i;
    pairs(count, 1) = j;
    ++count;
    coal::DistanceResult& res = results_[f];
    res.clear();  // pinocchio::computeDistance
    functors_[f](to_coal(placements[i]), obstacles[j].transform, requests_[f], res);
    const double d = res.min_distance;
    distance[f] = d;
    if (!(d <= act)) continue;  // too far for a row (or distances only)
    const Eigen::Vector3d p1 = res.nearest_points[0];
    Eigen::Vector3d n = res.normal;
    const double nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
    if (std::abs(nn - 1.0) > 1e-9) repair_normal(i, j, n, nn);
    link_point.row(f) = p1.transpose();
    normal.row(f) = n.transpose();
    if (!capsules) continue;
    if (i != last) {  // capsule centre and axis, once per link
      last = i;
      c = centers_.row(i).transpose();
      z = placements[i].rotation().col(2);
      half = bodies[i].half_length;
      inv_len = bodies[i].inv_length;
    }
    const double t = ((p1[0] - c[0]) * z[0] + (p1[1] - c[1]) * z[1] + (p1[2] - c[2]) * z[2] + half) * inv_len;
    s[f] = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
  }
}

double DistanceQuery::box_separation(int i, int j) const {
  // Separating axes (Gottschalk et al. 1996, OBBTree): along a unit axis L the two boxes are at
  // least |L . o - L . c| - sum_l a_l |L . A_l| - sum_k b_k |L . B_k| apart (o, c their centres,
  // A_l, B_k their axes, a, b their half extents), a lower bound on the body-obstacle distance;
  // the largest over the six face axes (as distances.py: _box_separation).
  const pinocchio::SE3& M = placements[i];
  const ObstacleShape& o = obstacles[j];
  const Eigen::Vector3d& a = bodies[i].half_extents;
  const Eigen::Vector3d& b = o.box_half;
  const Eigen::Vector3d& centre = M.translation();
  const Eigen::Vector3d& box = o.box_center;
  double c[3][3];  // |A_l . B_k|
  for (int l = 0; l < 3; ++l)
    for (int k2 = 0; k2 < 3; ++k2) {
      double dot = 0.0;
      for (int r = 0; r < 3; ++r) dot += M.rotation()(r, l) * o.box_rotation(r, k2);
      c[l][k2] = std::abs(dot);
    }
  double best = -kInf;
  for (int k2 = 0; k2 < 3; ++k2) {  // the obstacle's axes: |o . B_k - c . B_k| - b_k - ...
    double ob = 0.0, cb = 0.0;
    for (int r = 0; r < 3; ++r) {
      ob += box[r] * o.box_rotation(r, k2);
      cb += centre[r] * o.box_rotation(r, k2);
    }
    const double along = ob - cb;
    const double reach = a[0] * c[0][k2] + a[1] * c[1][k2] + a[2] * c[2][k2];
    best = std::max(best, std::abs(along) - b[k2] - reach);
  }
  for (int l = 0; l < 3; ++l) {  // the body's axes: |o . A_l - c . A_l| - a_l - ...
    double oa = 0.0, ca = 0.0;
    for (int r = 0; r < 3; ++r) {
      oa += box[r] * M.rotation()(r, l);
      ca += centre[r] * M.rotation()(r, l);
    }
    const double along = oa - ca;
    const double reach = b[0] * c[l][0] + b[1] * c[l][1] + b[2] * c[l][2];
    best = std::max(best, std::abs(along) - a[l] - reach);
  }
  return best;
}

void DistanceQuery::repair_normal(int i, int j, Eigen::Vector3d& n, double nn) const {
  if (std::isfinite(nn) && nn > 0.25) {
    n /= std::sqrt(nn);
    return;
  }
  const Eigen::Vector3d c = placements[i].translation();
  const Eigen::Vector3d z = placements[i].rotation().col(2);
  const double half = bodies[i].half_length;
  const Eigen::Vector3d& o = obstacles[j].center;
  const double t = std::clamp((o - c).dot(z), -half, half);
  const Eigen::Vector3d d = o - (c + t * z);
  const double nd = d.dot(d);
  n = nd > 1e-24 ? Eigen::Vector3d(d / std::sqrt(nd)) : Eigen::Vector3d(0.0, 0.0, 1.0);
}

int DistanceQuery::support_points(int pair, double band, double* points, double* heights) {
  const int i = pair / m;
  const RowMat3& local = bodies[i].vertices;
  const int p = static_cast<int>(local.rows());
  if (capsules || p == 0) return 0;
  const pinocchio::SE3& M = placements[i];
  RowMat3& world = world_[i];
  const Eigen::Vector3d n = normal.row(pair).transpose();
  const double d = distance[pair];
  const double offset = n.dot(link_point.row(pair).transpose()) + d;  // n . p_obstacle
  Eigen::VectorXd& h = heights_[i];
  int count_near = 0;
  for (int v = 0; v < p; ++v) {
    world.row(v) = (M.rotation() * local.row(v).transpose() + M.translation()).transpose();
    h[v] = -world.row(v).dot(n.transpose()) + offset;
    if (h[v] <= d + band) near_[count_near++] = v;
  }
  if (count_near > kSupportPoints) {
    // two unit vectors spanning the plane, the first the body's longest axis projected onto it
    // (its second longest where that is within 30 deg of n); _tangent_axes
    const Eigen::Matrix3d& R = M.rotation();
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    double norm_sq = 0.0;
    for (int k2 = 0; k2 < 2; ++k2) {
      const int axis = bodies[i].tangent_axes[k2];
      const double ax = R(0, axis), ay = R(1, axis), az = R(2, axis);
      const double along = ax * n[0] + ay * n[1] + az * n[2];
      u = Eigen::Vector3d(ax - along * n[0], ay - along * n[1], az - along * n[2]);
      norm_sq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
      if (norm_sq >= kSupportAxisMin) break;
    }
    const double scale = 1.0 / std::sqrt(norm_sq);
    const Eigen::Vector3d t0(u[0] * scale, u[1] * scale, u[2] * scale);
    const Eigen::Vector3d t1(n[1] * t0[2] - n[2] * t0[1], n[2] * t0[0] - n[0] * t0[2], n[0] * t0[1] - n[1] * t0[0]);
    int extreme[kSupportPoints];
    for (int dir = 0; dir < kSupportPoints; ++dir) {
      // the first vertex within kSupportTie of the largest score along the diagonal
      double best = -kInf;
      for (int r = 0; r < count_near; ++r) {
        const auto w = world.row(near_[r]);
        const double score = w.dot(t0.transpose()) * kTangentDirections[dir][0] +
                             w.dot(t1.transpose()) * kTangentDirections[dir][1];
        best = std::max(best, score);
      }
      int arg = 0;
      for (int r = 0; r < count_near; ++r) {
        const auto w = world.row(near_[r]);
        const double score = w.dot(t0.transpose()) * kTangentDirections[dir][0] +
                             w.dot(t1.transpose()) * kTangentDirections[dir][1];
        if (score >= best - kSupportTie) {
          arg = r;
          break;
        }
      }
      extreme[dir] = arg;
    }
    std::sort(extreme, extreme + kSupportPoints);
    const int unique = static_cast<int>(std::unique(extreme, extreme + kSupportPoints) - extreme);
    for (int r = 0; r < unique; ++r) near_[r] = near_[extreme[r]];  // extreme is sorted: in place
    count_near = unique;
  }
  for (int r = 0; r < count_near; ++r) {
    const int v = near_[r];
    for (int c = 0; c < 3; ++c) points[3 * r + c] = world(v, c);
    heights[r] = h[v];
  }
  return count_near;
}

int DistanceQuery::leading_point(int pair, const double* direction, double band, double* point,
                                 double* height) const {
  // DistanceQuery.leading_point: the vertices and heights support_points left in world_, heights_
  const int i = pair / m;
  const int p = static_cast<int>(bodies[i].vertices.rows());
  if (capsules || p == 0) return -1;
  const RowMat3& world = world_[i];
  const Eigen::VectorXd& h = heights_[i];
  const double limit = distance[pair] + band;
  double best = -kInf;
  for (int v = 0; v < p; ++v) {
    if (h[v] <= limit) continue;
    best = std::max(best, world(v, 0) * direction[0] + world(v, 1) * direction[1] + world(v, 2) * direction[2]);
  }
  if (best == -kInf) return -1;
  for (int v = 0; v < p; ++v) {  // the first vertex within kSupportTie of the largest score
    if (h[v] <= limit) continue;
    if (world(v, 0) * direction[0] + world(v, 1) * direction[1] + world(v, 2) * direction[2] >= best - kSupportTie) {
      for (int c = 0; c < 3; ++c) point[c] = world(v, c);
      *height = h[v];
      return v;
    }
  }
  return -1;
}

}  // namespace leadthrough
