// Bindings of the obstacle rows (distances.cpp, safety_rows.cpp): leadthrough/motion/native_rows.py
// gives them the interface of SafetyConstraints. Shapes are rebuilt in C++ from the Python coal
// shapes' numbers (kind, sizes, vertices and triangles), as the robot model is.
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include <mcheck.h>

#include <coal/shape/convex.h>
#include <coal/shape/geometric_shapes.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include "alloc_counter.hpp"
#include "safety_rows.hpp"
#include "bind_arrays.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

namespace {
using Points = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const std::int64_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

RowMat3 rows_of(const Points& p) {
  RowMat3 out(p.shape(0), 3);
  for (std::size_t r = 0; r < p.shape(0); ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = p(r, c);
  return out;
}

// kind: "box" (sizes: full edges x, y, z), "sphere" (radius), "capsule", "cylinder", "cone"
// (radius, length), "convex" (points, triangles with outward orientation)
std::shared_ptr<coal::CollisionGeometry> make_shape(const std::string& kind, const Eigen::VectorXd& sizes,
                                                    const Points& points, const Triangles& triangles) {
  auto need = [&](Eigen::Index count) {
    if (sizes.size() != count)
      throw std::invalid_argument("shape " + kind + " needs " + std::to_string(count) + " sizes");
  };
  if (kind == "box") {
    need(3);
    return std::make_shared<coal::Box>(sizes[0], sizes[1], sizes[2]);
  }
  if (kind == "sphere") {
    need(1);
    return std::make_shared<coal::Sphere>(sizes[0]);
  }
  if (kind == "capsule" || kind == "cylinder" || kind == "cone") {
    need(2);
    if (kind == "capsule") return std::make_shared<coal::Capsule>(sizes[0], sizes[1]);
    if (kind == "cylinder") return std::make_shared<coal::Cylinder>(sizes[0], sizes[1]);
    return std::make_shared<coal::Cone>(sizes[0], sizes[1]);
  }
  if (kind == "convex") {
    const auto np = static_cast<unsigned int>(points.shape(0));
    const auto nt = static_cast<unsigned int>(triangles.shape(0));
    auto verts = std::make_shared<std::vector<coal::Vec3s>>(np);
    for (unsigned int r = 0; r < np; ++r) (*verts)[r] = coal::Vec3s(points(r, 0), points(r, 1), points(r, 2));
    auto tris = std::make_shared<std::vector<coal::Triangle>>(nt);
    for (unsigned int r = 0; r < nt; ++r) {
      for (int c = 0; c < 3; ++c)
        if (triangles(r, c) < 0 || triangles(r, c) >= static_cast<std::int64_t>(np)) throw std::invalid_argument("triangle index out of range");
      (*tris)[r].set(static_cast<coal::Triangle::index_type>(triangles(r, 0)),
                     static_cast<coal::Triangle::index_type>(triangles(r, 1)),
                     static_cast<coal::Triangle::index_type>(triangles(r, 2)));
    }
    return std::make_shared<coal::Convex<coal::Triangle>>(verts, np, tris, nt);
  }
  throw std::invalid_argument("unknown shape kind " + kind);
}

pinocchio::SE3 se3(const Eigen::Matrix4d& M) {
  return pinocchio::SE3(Eigen::Matrix3d(M.topLeftCorner<3, 3>()), Eigen::Vector3d(M.topRightCorner<3, 1>()));
}

template <class T> nb::ndarray<nb::numpy, T> view(T* data, std::initializer_list<std::size_t> shape, nb::handle owner) {
  return nb::ndarray<nb::numpy, T>(data, shape, owner);
}
}  // namespace

void bind_rows(nb::module_& m) {
  m.def("_trace_rows_updates", [](SafetyConstraints& s, In2 q, In2 qd, int extra) {
    // test hook: glibc's mtrace (active when libc_malloc_debug is preloaded and MALLOC_TRACE
    // set) logs every malloc of every library during the updates at the rows of q, qd
    // (cycles, n), then of `extra` allocations (the positive control)
    if (q.shape(1) != (std::size_t)s.n || qd.shape(1) != (std::size_t)s.n || q.shape(0) != qd.shape(0))
      throw std::invalid_argument("q and qd must be (cycles, n)");
    int rows = 0;
    mtrace();
    for (std::size_t c = 0; c < q.shape(0); ++c) rows += s.update(q.data() + c * s.n, qd.data() + c * s.n);
    for (int i = 0; i < extra; ++i) {
      double* volatile p = new double[8];
      delete[] p;
    }
    muntrace();
    return rows;
  }, "rows"_a, "q"_a, "qd"_a, "extra"_a);

  nb::class_<SafetyConstraints>(m, "SafetyConstraints")
      .def(nb::init<const Robot&, bool, bool, double, double, double, double, double, double, double, double>(),
           "robot"_a, "damper"_a, "capsules"_a, "clearance"_a, "braking_time"_a, "dt"_a, "margin"_a,
           "activation_distance"_a, "gjk_tolerance"_a, "support_band"_a, "support_below"_a, nb::keep_alive<1, 2>())
      .def("add_body",
           [](SafetyConstraints& s, const std::string& kind, const Eigen::VectorXd& sizes, Points points,
              Triangles triangles, int joint, const Eigen::Matrix4d& placement, double radius, double length,
              double bound, Points vertices, int frame_a, int frame_b) {
             LinkBody body;
             body.shape = make_shape(kind, sizes, points, triangles);
             body.joint = joint;
             body.placement = se3(placement);
             body.radius = radius;
             body.half_length = 0.5 * length;
             body.inv_length = length > 1e-12 ? 1.0 / length : 0.0;
             body.bound = bound;
             body.vertices = rows_of(vertices);
             s.add_body(std::move(body), frame_a, frame_b);
           },
           "kind"_a, "sizes"_a, "points"_a, "triangles"_a, "joint"_a, "placement"_a, "radius"_a, "length"_a,
           "bound"_a, "vertices"_a, "frame_a"_a, "frame_b"_a)
      .def("add_obstacle",
           [](SafetyConstraints& s, const std::string& kind, const Eigen::VectorXd& sizes, Points points,
              Triangles triangles, const Eigen::Matrix4d& transform, const Eigen::Vector3d& box_center,
              const Eigen::Matrix3d& box_rotation, const Eigen::Vector3d& box_half, const Eigen::Vector3d& center,
              Points vertices) {
             ObstacleShape o;
             o.geometry = make_shape(kind, sizes, points, triangles);
             o.transform = coal::Transform3s(Eigen::Matrix3d(transform.topLeftCorner<3, 3>()),
                                             Eigen::Vector3d(transform.topRightCorner<3, 1>()));
             o.box_center = box_center;
             o.box_rotation = box_rotation;
             o.box_half = box_half;
             o.center = center;
             o.vertices = rows_of(vertices);
             s.add_obstacle(std::move(o));
           },
           "kind"_a, "sizes"_a, "points"_a, "triangles"_a, "transform"_a, "box_center"_a, "box_rotation"_a,
           "box_half"_a, "center"_a, "vertices"_a)
      .def("finish", &SafetyConstraints::finish, "max_rows"_a)
      .def("update", [](SafetyConstraints& s, In1 q, In1 qd) {
             if (q.shape(0) != (std::size_t)s.n || qd.shape(0) != (std::size_t)s.n)
               throw std::invalid_argument("q and qd must have one entry per joint");
             CountingScope scope;
             return s.update(q.data(), qd.data());
           })
      .def_ro("count", &SafetyConstraints::count)
      .def_ro("ok", &SafetyConstraints::ok)
      .def_ro("min_distance", &SafetyConstraints::min_distance)
      .def_ro("max_rows", &SafetyConstraints::max_rows)
      .def_prop_ro("pair_count", [](const SafetyConstraints& s) { return s.query.count; })
      .def("view", [](nb::handle h, const std::string& name) -> nb::object {
             auto& s = nb::cast<SafetyConstraints&>(h);
             const std::size_t rows = s.max_rows, k = s.query.k, mm = s.query.m;
             if (name == "A") return nb::cast(view(s.A.data(), {rows, (std::size_t)s.n}, h));
             if (name == "b") return nb::cast(view(s.b.data(), {rows}, h));
             if (name == "distance") return nb::cast(view(s.distance.data(), {rows}, h));
             if (name == "room") return nb::cast(view(s.room.data(), {rows}, h));
             if (name == "depth") return nb::cast(view(s.depth.data(), {rows}, h));
             if (name == "link") return nb::cast(view(s.link.data(), {rows}, h));
             if (name == "obstacle") return nb::cast(view(s.obstacle.data(), {rows}, h));
             if (name == "vertex") return nb::cast(view(s.vertex.data(), {rows}, h));
             if (name == "end") return nb::cast(view(s.end.data(), {rows}, h));
             if (name == "pair_distance") return nb::cast(view(s.query.distance.data(), {k, mm}, h));
             if (name == "link_point") return nb::cast(view(s.query.link_point.data(), {k, mm, 3}, h));
             if (name == "normal") return nb::cast(view(s.query.normal.data(), {k, mm, 3}, h));
             if (name == "s") return nb::cast(view(s.query.s.data(), {k, mm}, h));
             if (name == "computed")
               return nb::cast(view(reinterpret_cast<bool*>(s.query.computed.data()), {k, mm}, h));
             throw std::invalid_argument("no array " + name);
           });
}
