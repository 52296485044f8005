// Thin pybind11 layer over the otm kernel: converts arrays, releases the GIL while stepping, calls a
// Python progress callback every N steps (which is where Ctrl-C is honoured). Defaults live in Python.
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <optional>
#include <sstream>

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

#include "otm/parallel.hpp"
#include "otm/solver.hpp"

namespace py = pybind11;
using otm::Simulation;

namespace {

template <class T>
using CArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

template <class T>
const T* checked(const CArray<T>& a, py::ssize_t rows, py::ssize_t cols, const char* name) {
  const py::ssize_t want = rows * cols;
  if (a.size() != want) {
    std::ostringstream msg;
    msg << name << ": expected " << rows << " x " << cols << " values, got " << a.size();
    throw py::value_error(msg.str());
  }
  return a.data();
}

// The state's arrays exist once initialise() has set them up: before it, an accessor raises this
// instead of reading past an empty array.
const Simulation& initialised(const Simulation& s, const char* what) {
  if (!s.initialised()) throw std::runtime_error(std::string("Simulation.") + what + " before initialise(): call initialise() first");
  return s;
}

// A NumPy view of kernel memory that keeps the Simulation alive.
template <class T>
py::array view(py::object owner, T* data, std::vector<py::ssize_t> shape) {
  return py::array_t<T>(shape, data, owner);
}

std::string describe(const otm::Instability& e) {
  std::ostringstream msg;
  msg << "step " << e.step << ", t = " << e.time << " s: " << e.cause;
  if (e.point >= 0)
    msg << " at point " << e.point << " (" << e.where[0] << ", " << e.where[1] << ", " << e.where[2] << ")";
  return msg.str();
}

py::object instability_type;

[[noreturn]] void raise_instability(const otm::Instability& e) {
  py::object exc = instability_type(describe(e));
  exc.attr("step") = e.step;
  exc.attr("time") = e.time;
  exc.attr("cause") = e.cause;
  exc.attr("point") = e.point;
  exc.attr("where") = py::make_tuple(e.where[0], e.where[1], e.where[2]);
  PyErr_SetObject(instability_type.ptr(), exc.ptr());
  throw py::error_already_set();
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "otmfrac kernel: OTM with local max-ent shape functions, eigen-erosion, rigid contact";

  instability_type = py::reinterpret_borrow<py::object>(
      PyErr_NewException("otmfrac._core.InstabilityError", PyExc_RuntimeError, nullptr));
  m.attr("InstabilityError") = instability_type;
  m.attr("has_openmp") =
#ifdef OTM_HAVE_OPENMP
      true;
#else
      false;
#endif

  m.def("set_num_threads", [](int n) {
#ifdef OTM_HAVE_OPENMP
    if (n > 0) omp_set_num_threads(n);
#else
    (void)n;
#endif
  });
  m.def("set_parallel_thresholds", [](int heavy, int cheap, std::optional<int> block_points) {
    // Loops over fewer items run on one thread, and the nodal sums' point blocks hold at least
    // block_points points (otm/parallel.hpp); for tests and benchmarks. None keeps block_points.
    const int points = block_points.value_or(otm::parallel_thresholds.block_points);
    if (heavy < 1 || cheap < 1 || points < 1)
      throw py::value_error("set_parallel_thresholds: heavy = " + std::to_string(heavy) + ", cheap = " +
                            std::to_string(cheap) + ", block_points = " + std::to_string(points) +
                            "; expected integers >= 1");
    otm::parallel_thresholds.heavy = heavy;
    otm::parallel_thresholds.cheap = cheap;
    otm::parallel_thresholds.block_points = points;
  }, py::arg("heavy"), py::arg("cheap"), py::arg("block_points") = py::none());
  m.def("get_parallel_thresholds", []() {
    return py::make_tuple(otm::parallel_thresholds.heavy, otm::parallel_thresholds.cheap,
                          otm::parallel_thresholds.block_points);
  });
  m.def("thread_round_trip_ns", [](int round_trips, double max_seconds) {
    // otm/parallel.hpp: where the host put the two vCPUs, for the benchmarks' records.
    if (round_trips < 1)
      throw py::value_error("thread_round_trip_ns: round_trips = " + std::to_string(round_trips) +
                            "; expected an integer >= 1");
    if (!(max_seconds > 0.0) || !std::isfinite(max_seconds))
      throw py::value_error("thread_round_trip_ns: max_seconds = " + std::to_string(max_seconds) +
                            "; expected a finite number of seconds > 0");
    py::gil_scoped_release release;
    return otm::thread_round_trip_ns(round_trips, max_seconds);
  }, py::arg("round_trips"), py::arg("max_seconds"));
  m.def("parallel_probe", [](const std::string& kind, int units, int threads) {
    // otm/parallel.hpp: the host's ceiling for a second thread, beside the step's own ratio.
    otm::ProbeKind k;
    if (kind == "arithmetic")
      k = otm::ProbeKind::arithmetic;
    else if (kind == "stream")
      k = otm::ProbeKind::stream;
    else
      throw py::value_error("parallel_probe: kind = '" + kind + "'; expected 'arithmetic' or 'stream'");
    if (units < 1)
      throw py::value_error("parallel_probe: units = " + std::to_string(units) + "; expected an integer >= 1");
    if (threads < 1)
      throw py::value_error("parallel_probe: threads = " + std::to_string(threads) + "; expected an integer >= 1");
    otm::ProbeResult r;
    {
      py::gil_scoped_release release;
      r = otm::parallel_probe(k, units, threads);
    }
    return py::make_tuple(r.seconds, r.checksum);
  }, py::arg("kind"), py::arg("units"), py::arg("threads"));
  m.def("get_max_threads", []() {
#ifdef OTM_HAVE_OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
  });

  py::class_<otm::Material>(m, "Material")
      .def(py::init([](double density, double E, double nu, bool fracture, double gc, double eps, double c) {
             otm::Material mat;
             mat.density = density;
             mat.youngs_modulus = E;
             mat.poisson_ratio = nu;
             mat.fracture = fracture;
             mat.fracture_energy = gc;
             mat.epsilon = eps;
             mat.erosion_constant = c;
             return mat;
           }),
           py::arg("density"), py::arg("youngs_modulus"), py::arg("poisson_ratio"), py::arg("fracture") = false,
           py::arg("fracture_energy") = 0.0, py::arg("epsilon") = 0.0, py::arg("erosion_constant") = 1.0)
      .def_readonly("density", &otm::Material::density)
      .def_readonly("youngs_modulus", &otm::Material::youngs_modulus)
      .def_readonly("poisson_ratio", &otm::Material::poisson_ratio)
      .def("p_wave_modulus", &otm::Material::p_wave_modulus);

  py::class_<otm::RigidBody>(m, "RigidBody")
      .def(py::init([](std::string name, std::string kind, Eigen::Vector3d point, Eigen::Vector3d direction,
                       double radius, double length, double mass, Eigen::Vector3d velocity) {
             otm::RigidBody b;
             b.name = std::move(name);
             if (kind == "plane") b.shape = otm::RigidShape::plane;
             else if (kind == "cylinder") b.shape = otm::RigidShape::cylinder;
             else throw py::value_error("RigidBody kind: expected 'plane' or 'cylinder', got '" + kind + "'");
             if (direction.norm() == 0.0) throw py::value_error("RigidBody direction: must be non-zero");
             b.point = point;
             b.direction = direction.normalized();
             b.radius = radius;
             b.length = length;
             b.mass = mass;
             b.velocity = velocity;
             return b;
           }),
           py::arg("name"), py::arg("kind"), py::arg("point"), py::arg("direction"), py::arg("radius") = 0.0,
           py::arg("length") = 0.0, py::arg("mass") = 0.0, py::arg("velocity") = Eigen::Vector3d::Zero())
      .def_readonly("name", &otm::RigidBody::name)
      .def_readonly("mass", &otm::RigidBody::mass)
      .def("penetration", [](const otm::RigidBody& b, Eigen::Vector3d x) {
        Eigen::Vector3d n;
        double d = b.penetration(x, n);
        return py::make_tuple(d, n);
      })
      .def("clearance", [](const otm::RigidBody& body, CArray<double> x) {
        // Distance of each row of x (n, 3) to the solid, 0 inside it (RigidBody::clearance), at the
        // body's initial position; the direction is normalised as Simulation::add_rigid does.
        otm::RigidBody b = body;
        b.direction.normalize();
        const py::ssize_t n = x.ndim() == 2 ? x.shape(0) : 0;
        const double* p = checked(x, n, 3, "x");
        py::array_t<double> out(n);
        double* o = out.mutable_data();
        for (py::ssize_t i = 0; i < n; ++i) o[i] = b.clearance(Eigen::Vector3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
        return out;
      });

  py::class_<Simulation>(m, "Simulation")
      .def(py::init([](CArray<double> node_x, CArray<double> node_h, CArray<double> point_x,
                       CArray<double> point_volume, CArray<double> point_h, CArray<int> point_material,
                       std::vector<otm::Material> materials, double gamma, double support_tolerance, double cfl,
                       double contact_penalty, double energy_tolerance, double skin_fraction,
                       double contact_damping, double resolve_strain, bool principal_strains_where_read,
                       bool exact_rows_of_few_nodes) {
             const py::ssize_t n = node_h.size(), mp = point_volume.size();
             otm::SolverSettings s;
             s.lme.gamma = gamma;
             s.lme.support_tolerance = support_tolerance;
             s.cfl = cfl;
             s.contact_penalty = contact_penalty;
             s.contact_damping = contact_damping;
             s.energy_tolerance = energy_tolerance;
             s.skin_fraction = skin_fraction;
             s.resolve_strain = resolve_strain;
             s.principal_strains_where_read = principal_strains_where_read;
             s.exact_rows_of_few_nodes = exact_rows_of_few_nodes;
             const int* mat = checked(point_material, mp, 1, "point_material");
             for (py::ssize_t p = 0; p < mp; ++p)
               if (mat[p] < 0 || mat[p] >= static_cast<int>(materials.size()))
                 throw py::value_error("point_material: index out of range of materials");
             return new Simulation(checked(node_x, n, 3, "node_x"), node_h.data(), static_cast<int>(n),
                                   checked(point_x, mp, 3, "point_x"), point_volume.data(),
                                   checked(point_h, mp, 1, "point_h"), mat, static_cast<int>(mp),
                                   std::move(materials), s);
           }),
           py::arg("node_x"), py::arg("node_h"), py::arg("point_x"), py::arg("point_volume"), py::arg("point_h"),
           py::arg("point_material"), py::arg("materials"), py::arg("gamma"), py::arg("support_tolerance"),
           py::arg("cfl"), py::arg("contact_penalty"), py::arg("energy_tolerance"), py::arg("skin_fraction"),
           py::arg("contact_damping") = 0.0, py::arg("resolve_strain") = 0.0,
           py::arg("principal_strains_where_read") = true, py::arg("exact_rows_of_few_nodes") = true)
      .def("set_node_velocity",
           [](Simulation& s, CArray<double> v) { s.set_node_velocity(checked(v, s.n_nodes(), 3, "velocity")); })
      .def("set_fixed", [](Simulation& s, CArray<std::uint8_t> f) { s.set_fixed(checked(f, s.n_nodes(), 1, "fixed")); })
      .def("set_gravity", &Simulation::set_gravity)
      .def("add_rigid", &Simulation::add_rigid)
      .def("set_blockers",
           [](Simulation& s, CArray<double> rects) {
             const py::ssize_t k = rects.size() / 9;
             const double* r = checked(rects, k, 9, "blockers");
             std::vector<otm::Rect> out(k);
             for (py::ssize_t i = 0; i < k; ++i)
               for (int d = 0; d < 3; ++d) {
                 out[i].centre[d] = r[9 * i + d];
                 out[i].half_edge1[d] = r[9 * i + 3 + d];
                 out[i].half_edge2[d] = r[9 * i + 6 + d];
               }
             s.set_blockers(std::move(out));
           })
      .def("set_fracture_region", &Simulation::set_fracture_region)
      .def("set_mirror_plane", &Simulation::set_mirror_plane, py::arg("axis"))
      .def("fail_points",
           [](Simulation& s, std::vector<int> points) {
             otm::Instability e;
             if (!s.fail_points(points, e)) raise_instability(e);
           })
      .def("add_tracer", &Simulation::add_tracer)
      .def("set_bodies",
           [](Simulation& s, CArray<int> node_body, CArray<int> point_body, std::vector<double> body_spacing,
              CArray<int> triangles) {
             const int* nb = checked(node_body, s.n_nodes(), 1, "node_body");
             const int* pb = checked(point_body, s.n_points(), 1, "point_body");
             const int n_bodies = static_cast<int>(body_spacing.size());
             for (py::ssize_t i = 0; i < node_body.size(); ++i)
               if (nb[i] < 0 || nb[i] >= n_bodies) throw py::value_error("node_body: expected indices into body_spacing");
             for (py::ssize_t i = 0; i < point_body.size(); ++i)
               if (pb[i] < 0 || pb[i] >= n_bodies) throw py::value_error("point_body: expected indices into body_spacing");
             for (double h : body_spacing)
               if (!(h > 0.0)) throw py::value_error("body_spacing: expected spacings > 0");
             const py::ssize_t nt = triangles.size() / 3;
             const int* tri = checked(triangles, nt, 3, "triangles");
             for (py::ssize_t i = 0; i < 3 * nt; ++i)
               if (tri[i] < 0 || tri[i] >= s.n_nodes()) throw py::value_error("triangles: node index out of range");
             for (py::ssize_t i = 0; i < nt; ++i)
               if (nb[tri[3 * i]] != nb[tri[3 * i + 1]] || nb[tri[3 * i]] != nb[tri[3 * i + 2]])
                 throw py::value_error("triangles: a triangle's nodes belong to different bodies");
             s.set_bodies(nb, pb, body_spacing, tri, static_cast<int>(nt));
           },
           py::arg("node_body"), py::arg("point_body"), py::arg("body_spacing"), py::arg("triangles"))
      .def_property_readonly("n_bodies", &Simulation::n_bodies)
      .def("body_pairs", &Simulation::body_pairs)
      .def("take_pair_impulses",
           [](Simulation& s) {
             std::vector<double> v = s.take_pair_impulses();
             py::array_t<double> out({static_cast<py::ssize_t>(v.size() / 3), py::ssize_t(3)});
             std::copy(v.begin(), v.end(), out.mutable_data());
             return out;
           })
      .def("initialise",
           [](Simulation& s) {
             otm::Instability e;
             bool ok;
             {
               py::gil_scoped_release release;
               ok = s.initialise(e);
             }
             if (!ok) raise_instability(e);
           })
      .def(
          "advance",
          [](Simulation& s, double t_target, py::object callback, int every) {
            otm::Instability e;
            bool ok;
            bool interrupted = false;
            std::function<bool()> progress;
            if (!callback.is_none()) {
              progress = [&]() {
                py::gil_scoped_acquire acquire;
                if (PyErr_CheckSignals() != 0) {
                  interrupted = true;
                  return false;
                }
                try {
                  py::object r = callback();
                  if (!r.is_none() && !r.cast<bool>()) return false;
                } catch (py::error_already_set&) {
                  interrupted = true;
                  return false;
                }
                return true;
              };
            }
            {
              py::gil_scoped_release release;
              ok = s.advance(t_target, progress, every, e);
            }
            if (interrupted) throw py::error_already_set();
            if (!ok) raise_instability(e);
          },
          py::arg("t_target"), py::arg("callback") = py::none(), py::arg("callback_every") = 50)
      .def("save_state",
           [](Simulation& s) {
             initialised(s, "save_state()");
             otm::Instability e;
             Simulation::StateMap state;
             {
               py::gil_scoped_release release;
               state = s.export_state(e);
             }
             if (e.happened) raise_instability(e);
             py::dict d;
             for (auto& kv : state) {
               py::array_t<double> a(static_cast<py::ssize_t>(kv.second.size()));
               std::copy(kv.second.begin(), kv.second.end(), a.mutable_data());
               d[py::str(kv.first)] = a;
             }
             return d;
           })
      .def("load_state",
           [](Simulation& s, py::dict d) {
             initialised(s, "load_state()");  // (a state loads into a Simulation initialised from its scene)
             Simulation::StateMap state;
             for (auto item : d) {
               auto a = py::cast<CArray<double>>(item.second);
               state.emplace_back(py::cast<std::string>(item.first), std::vector<double>(a.data(), a.data() + a.size()));
             }
             std::string problem;
             otm::Instability e;
             bool ok;
             {
               py::gil_scoped_release release;
               ok = s.import_state(state, problem, e);
             }
             if (e.happened) raise_instability(e);
             if (!ok) throw py::value_error("load_state: " + problem);
           })
      .def_property_readonly("time", &Simulation::time)
      .def_property_readonly("step", &Simulation::step)
      .def_property_readonly("dt", &Simulation::dt)
      .def_property_readonly("dt_next", &Simulation::dt_next)
      .def_property_readonly("dt_min", &Simulation::dt_min)
      .def_property_readonly("dt_max", &Simulation::dt_max)
      .def_property_readonly("n_nodes", &Simulation::n_nodes)
      .def_property_readonly("n_points", &Simulation::n_points)
      .def_property_readonly("n_tracers", &Simulation::n_tracers)
      .def_property_readonly("n_failed", &Simulation::n_failed)
      .def_property_readonly("n_isolated", &Simulation::n_isolated)
      .def_property_readonly("gershgorin_skips", &Simulation::gershgorin_skips)
      .def_property_readonly("few_row_steps", &Simulation::few_row_steps)
      .def_property_readonly("lagged_omega2_last", &Simulation::lagged_omega2_last)
      .def_property_readonly("n_debris", &Simulation::n_debris)
      .def_property_readonly("debris_mass", &Simulation::debris_mass)
      .def("debris_momentum", &Simulation::debris_momentum)
      .def_property_readonly("added_mass", &Simulation::added_mass)
      .def("n_fragments",
           [](const Simulation& s) {
             const int n = s.n_fragments();
             if (n < 0) throw std::runtime_error("n_fragments() before initialise(): there are no support lists yet");
             return n;
           })
      .def("highest_frequency2",
           [](const Simulation& s, int iterations) {
             initialised(s, "highest_frequency2()");
             py::gil_scoped_release release;
             return s.highest_frequency2(iterations);
           },
           py::arg("iterations") = 100)
      .def("gershgorin_rows",
           [](Simulation& s, bool mass_scaled) {
             initialised(s, "gershgorin_rows()");
             py::array_t<double> out(s.n_nodes());
             s.gershgorin_rows(mass_scaled, out.mutable_data());
             return out;
           },
           py::arg("mass_scaled") = false)
      .def("node_support_counts",
           [](const Simulation& s) {
             initialised(s, "node_support_counts()");
             py::array_t<int> out({static_cast<py::ssize_t>(s.n_nodes()), py::ssize_t(2)});
             std::vector<int> intact(s.n_nodes()), failed(s.n_nodes());
             s.node_support_counts(intact.data(), failed.data());
             for (int a = 0; a < s.n_nodes(); ++a) { out.mutable_at(a, 0) = intact[a]; out.mutable_at(a, 1) = failed[a]; }
             return out;
           })
      .def("fragment_labels",
           [](const Simulation& s) {
             py::array_t<int> out(s.n_points());
             if (s.n_fragments(out.mutable_data()) < 0)
               throw std::runtime_error("fragment_labels() before initialise(): there are no support lists yet");
             return out;
           })
      .def("momentum_defect", &Simulation::momentum_defect)
      .def_property_readonly("remap_energy", &Simulation::remap_energy)
      .def_property_readonly("newton_mean", &Simulation::newton_mean)
      .def_property_readonly("solve_fraction", &Simulation::solve_fraction)
      .def_property_readonly("support_rebuilds", &Simulation::support_rebuilds)
      .def_property_readonly("support_fast_node_checks", &Simulation::support_fast_node_checks)
      .def_property_readonly("tail_handoffs", &Simulation::tail_handoffs)
      .def("mean_support_size", [](const Simulation& s) { return initialised(s, "mean_support_size()").mean_support_size(); })
      .def("energy_residual", [](const Simulation& s) { return initialised(s, "energy_residual()").energy_residual(); })
      .def("energies",
           [](const Simulation& s) {
             initialised(s, "energies()");
             const otm::Energies e = s.energies();
             py::dict d;
             // The names of otmfrac.variables.ENERGY_TERMS (the result variables), so that Python
             // reads the balance by the registry without a table of its own.
             d["kinetic_energy"] = e.kinetic;
             d["rigid_kinetic_energy"] = e.rigid_kinetic;
             d["strain_energy"] = e.strain;
             d["contact_energy"] = e.contact;
             d["fracture_energy"] = e.fracture;
             d["contact_dissipation"] = e.contact_dissipation;
             d["remap_energy"] = e.remap;
             d["external_work"] = e.external_work;
             return d;
           })
      .def("take_impulses",
           [](Simulation& s) {
             std::vector<double> v = s.take_impulses();
             py::array_t<double> out({static_cast<py::ssize_t>(s.n_rigid()), py::ssize_t(3)});
             std::copy(v.begin(), v.end(), out.mutable_data());
             return out;
           })
      .def("rigid_position",
           [](const Simulation& s) {
             py::array_t<double> out({static_cast<py::ssize_t>(s.n_rigid()), py::ssize_t(3)});
             for (int r = 0; r < s.n_rigid(); ++r)
               for (int d = 0; d < 3; ++d) out.mutable_at(r, d) = s.rigid_position()[r][d];
             return out;
           })
      .def("rigid_velocity",
           [](const Simulation& s) {
             py::array_t<double> out({static_cast<py::ssize_t>(s.n_rigid()), py::ssize_t(3)});
             for (int r = 0; r < s.n_rigid(); ++r)
               for (int d = 0; d < 3; ++d) out.mutable_at(r, d) = s.rigid()[r].velocity[d];
             return out;
           })
      .def("timers",
           [](const Simulation& s) {
             py::dict d;
             auto t = s.timers();
             for (int i = 0; i < otm::n_phases; ++i) d[otm::phase_names[i]] = t[i];
             return d;
           })
      .def("part_seconds",
           [](const Simulation& s) {
             const std::vector<double>& t = s.part_seconds();
             py::array_t<double> out({py::ssize_t(2), static_cast<py::ssize_t>(t.size() / 2)});
             for (std::size_t i = 0; i < t.size(); ++i) out.mutable_data()[i] = t[i];
             return out;
           },
           "(2, threads) seconds each thread of the passes over the point blocks was busy in them since "
           "initialise (or since that team's size changed): row 0 the point update (gather), row 1 the "
           "shape functions with the nodal sums")
      .def_property_readonly("node_x", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "node_x");
        return view(o, s.node_x(), {s.n_nodes(), 3});
      })
      .def_property_readonly("node_v", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "node_v");
        return view(o, s.node_v(), {s.n_nodes(), 3});
      })
      .def("node_momentum",
           [](const Simulation& s) {
             initialised(s, "node_momentum()");
             py::array_t<double> out({static_cast<py::ssize_t>(s.n_nodes()), py::ssize_t(3)});
             std::copy(s.node_momentum(), s.node_momentum() + 3 * s.n_nodes(), out.mutable_data());
             return out;
           })
      .def_property_readonly("node_mass", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "node_mass");
        return view(o, s.node_mass(), {s.n_nodes()});
      })
      .def_property_readonly("point_x", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "point_x");
        return view(o, s.point_x(), {s.n_points(), 3});
      })
      .def_property_readonly("point_F", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "point_F");
        return view(o, s.point_F(), {s.n_points(), 9});
      })
      .def_property_readonly("point_failed", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "point_failed");
        return view(o, s.point_failed(), {s.n_points()});
      })
      .def_property_readonly("point_volume", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "point_volume");
        return view(o, s.point_volume(), {s.n_points()});
      })
      .def("tracer_x", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "tracer_x()");
        return py::array_t<double>({s.n_tracers(), 3}, s.point_x() + 3 * s.n_points()).attr("copy")();
      })
      .def("tracer_F", [](py::object o) {
        auto& s = o.cast<Simulation&>();
        initialised(s, "tracer_F()");
        return py::array_t<double>({s.n_tracers(), 9}, s.point_F() + 9 * s.n_points()).attr("copy")();
      })
      .def("point_velocity",
           [](const Simulation& s) {
             initialised(s, "point_velocity()");
             std::vector<double> all(3 * (s.n_points() + s.n_tracers()));
             s.point_velocity(all.data());
             py::array_t<double> out({s.n_points(), 3});
             std::copy(all.begin(), all.begin() + 3 * s.n_points(), out.mutable_data());
             return out;
           })
      .def("point_stress",
           [](const Simulation& s) {
             return py::array_t<double>({initialised(s, "point_stress()").n_points(), 9}, s.point_stress());
           })
      .def("point_energy_density", [](const Simulation& s) {
        return py::array_t<double>({initialised(s, "point_energy_density()").n_points()}, s.point_energy_density());
      });
}
