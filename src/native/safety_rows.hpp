// The obstacle rows of the motion QP (26f), mirroring leadthrough/motion/safety_rows.py
// (SafetyConstraints, SafetyRows): A u <= b, linear in the joint accelerations u, from
// requirement (19) in the "damper" or the "vertex" formulation, with the links as capsules
// or convex bodies. Kinematics (joint placements, joint Jacobians and their time variation,
// the capsule end frames' Jacobians) are computed here with Pinocchio at (q, qd).
#pragma once
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "distances.hpp"
#include "robot.hpp"

namespace leadthrough {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class SafetyConstraints {
 public:
  // damper: formulation "damper" (else "vertex"); capsules: link geometry "capsules" (else
  // "convex"); clearance, margin, activation_distance [m], braking_time T_s, dt [s];
  // support_band, support_below [m]: the convex damper's near-vertex rows
  SafetyConstraints(const Robot& robot, bool damper, bool capsules, double clearance, double braking_time,
                    double dt, double margin, double activation_distance, double gjk_tolerance,
                    double support_band, double support_below);
  // a capsule (the frames of its end points a, b in the robot) or a convex body
  void add_body(LinkBody body, int frame_a, int frame_b);
  void add_obstacle(ObstacleShape obstacle) { query.add_obstacle(std::move(obstacle)); }
  void finish(int max_rows);
  // rows for q [rad], qd_k [rad/s] (n each); returns the row count (0 and ok = false if not finite)
  int update(const double* q, const double* qd);

  DistanceQuery query;
  int n, max_rows = 0, count = 0;
  bool ok = true;
  double min_distance;
  // SafetyRows, the first `count` rows valid
  RowMat A;
  Eigen::VectorXd b, distance, room, depth;
  VecI link, obstacle, vertex, end;

 private:
  int damper_rows(int P, const double* qd);   // the rows written: witnesses, then near segment ends
  int select_pairs();
  int vertex_rows(int P, const double* qd);
  void fill_segments();
  void point_rows(int P, const double* qd);
  // the row at pair's leading vertex (witness row r) written at `row`: 1, or 0 (none)
  int leading_vertex(int pair, int r, int row, const double* qd);

  const Robot& robot_;
  pinocchio::Data data_;
  Eigen::VectorXd config_;
  bool damper_, capsules_;
  double clearance_, braking_time_, dt_, margin_, clear_, support_band_, support_below_;
  std::vector<int> frame_a_, frame_b_;
  RowMat support_;                 // (k, n): 1 where a joint moves body i
  std::vector<int> sel_;           // the pairs within the activation distance (flat index)
  Mat6X frame_jacobian_;           // getFrameJacobian scratch (6, n)
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> seg_jacobian_;  // (k * 2) linear end Jacobians
  RowMat3 segment_;                // (k * 2, 3) end points
  // per row of the point rows: point, normal, height, body
  RowMat3 points_, normals_;
  Eigen::VectorXd heights_;
  Eigen::VectorXd own_;  // each row's ceiling height: its held room's bound (_own)
  std::vector<int> row_body_;
  std::vector<int> row_end_;   // the capsule damper rows' segment end (-1: the witness)
  Eigen::VectorXd c_, cdot_;
};

}  // namespace leadthrough
