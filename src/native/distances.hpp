// Link-obstacle distances with coal (GJK/EPA), mirroring leadthrough/motion/distances.py
// (DistanceQuery, PairDistances): one coal shape per body (a capsule per link, or a convex piece
// of a link) attached to a joint, one per obstacle fixed in the base, one coal::ComputeDistance
// per body-obstacle pair (what Pinocchio's GeometryData holds for the Python query), the same
// requests (tolerances, signed distance, cached GJK guess) and the same pre-filter.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <coal/collision_data.h>
#include <coal/distance.h>

#include "robot.hpp"  // Pinocchio's Model, Data, SE3

namespace leadthrough {

using RowMat3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using VecI = Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>;

// One link body: its coal shape, the joint that moves it and its placement in that joint's frame.
struct LinkBody {
  std::shared_ptr<coal::CollisionGeometry> shape;
  int joint = 0;
  pinocchio::SE3 placement;
  double radius = 0.0;      // [m] capsule radius (0 for a convex body)
  double half_length = 0.0; // [m] half the capsule's segment (0 for a convex body)
  double inv_length = 0.0;  // [1/m] 1 / segment length (0 for a point-like segment)
  double bound = 0.0;       // [m] radius of a sphere about the shape frame's origin containing it
  RowMat3 vertices;         // [m] extreme points in the shape frame (convex bodies; empty otherwise)
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  // [m] box about the shape frame's origin
                                                           // containing the vertices (finish())
  int tangent_axes[2] = {0, 1};  // support_points' basis: the longest and second longest axis of
                                 // half_extents, ties to the lower (finish(); _tangent_axes)
};

// One obstacle: coal geometry and placement, the oriented bounding box of the pre-filter, the
// centre of its vertices' axis-aligned box (for a degenerate normal) and its vertices.
struct ObstacleShape {
  std::shared_ptr<coal::CollisionGeometry> geometry;
  coal::Transform3s transform;
  Eigen::Vector3d box_center, box_half, center;
  Eigen::Matrix3d box_rotation;
  RowMat3 vertices;
};

class DistanceQuery {
 public:
  static constexpr int kSupportPoints = 4;  // SUPPORT_POINTS
  static constexpr double kSupportTie = 1e-9;  // [m] SUPPORT_TIE (motion/distances.py)
  static constexpr double kSupportAxisMin = 0.25;  // SUPPORT_AXIS_MIN

  DistanceQuery(double activation_distance, double gjk_tolerance, bool witnesses, bool capsules);
  void add_body(LinkBody body);
  void add_obstacle(ObstacleShape obstacle);
  void finish();  // builds the functors and preallocates every per-pair buffer
  // distances at the joint placements data.oMi (forward kinematics up to date)
  void compute_from_kinematics(const pinocchio::Data& data);
  // support_points: writes up to kSupportPoints points and heights; returns the count
  int support_points(int pair, double band, double* points, double* heights);
  // leading_point: of the body's vertices farther than band from the supporting plane, the one
  // farthest along direction (3), from the last support_points call for pair; writes its point
  // (3) and height; returns its index or -1
  int leading_point(int pair, const double* direction, double band, double* point, double* height) const;

  double activation_distance;
  bool witnesses, capsules;
  int k = 0, m = 0;
  std::vector<LinkBody> bodies;
  std::vector<ObstacleShape> obstacles;

  // PairDistances, flat over pairs f = i m + j
  Eigen::VectorXd distance, sq, s;
  RowMat3 link_point, normal;
  std::vector<std::uint8_t> computed;  // bool per pair (numpy bool view)
  Eigen::Matrix<std::int64_t, Eigen::Dynamic, 2, Eigen::RowMajor> pairs;
  int count = 0;
  std::vector<pinocchio::SE3> placements;  // oMg of each body

 private:
  void evaluate();
  void repair_normal(int i, int j, Eigen::Vector3d& n, double nn) const;

  // the pre-filter's second bound (convex bodies): separation of the body's box and the
  // obstacle's box along their six face axes
  double box_separation(int i, int j) const;

  double tolerance_;
  Eigen::VectorXd threshold_sq_;
  Eigen::VectorXd box_threshold_sq_;  // (activation + smallest half extent)^2: below, no box test
  RowMat3 centers_;
  std::vector<coal::ComputeDistance> functors_;
  std::vector<coal::DistanceRequest> requests_;
  std::vector<coal::DistanceResult> results_;
  std::vector<RowMat3> world_;          // convex bodies' vertices in the base frame
  std::vector<Eigen::VectorXd> heights_;
  std::vector<int> near_;
};

}  // namespace leadthrough
