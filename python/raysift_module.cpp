// The Python extension module raysift._raysift (pybind11): a Scene of
// triangles, built into any registered structure, traced with numpy arrays
// of rays. Arrays come in through the buffer protocol and are read where
// they lie (float32 or float64, any strides) into the ray records the
// structures trace; a (N, 8) float32 C-contiguous array of records is traced
// in place. The GIL is released while building and tracing. Bad input
// raises TypeError (dtype) or ValueError (shape, range, parameter, file)
// naming the argument and what was expected.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <string>

#include "raysift/accel/accel.h"
#include "raysift/accel/queries.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"

namespace py = pybind11;
using namespace raysift;

namespace {

std::string shape_of(const py::array& a) {
    std::string s = "(";
    for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
    return s + (a.ndim() == 1 ? ",)" : ")");
}

/// `a` as a py::array, or TypeError naming `name`.
py::array as_array(const py::handle& obj, const char* name) {
    if (py::isinstance<py::array>(obj)) return py::reinterpret_borrow<py::array>(obj);
    py::array a = py::array::ensure(obj);
    if (a) return a;
    throw py::type_error(std::string(name) + ": expected a numpy array or a nested sequence of numbers");
}

/// Checks an (N, cols) array of a real dtype (float or integer kinds) and returns N.
size_t check_rows(const py::array& a, const char* name, py::ssize_t cols, const char* kinds) {
    const char kind = a.dtype().kind();
    const bool real =
        std::string(kinds).find(kind) != std::string::npos && (kind != 'f' || a.itemsize() == 4 || a.itemsize() == 8);
    if (!real)
        throw py::type_error(std::string(name) + ": expected a" +
                             (std::string(kinds) == "iu" ? "n integer" : " float32 or float64") + " array, got dtype " +
                             std::string(py::str(a.dtype())));
    if (a.dtype().byteorder() == '>')
        throw py::type_error(std::string(name) + ": expected an array in the machine's byte order, got dtype " +
                             std::string(py::str(a.dtype())));
    if (a.ndim() != 2 || a.shape(1) != cols)
        throw py::value_error(std::string(name) + ": expected an array of shape (N, " + std::to_string(cols) +
                              "), got " + shape_of(a));
    return size_t(a.shape(0));
}

/// A whole number held in a double, as text.
std::string whole(double x) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.0f", x);
    return buf;
}

/// Element (i, c) of a 2D array of any real dtype, as double (strided, unchecked).
struct Reader {
    const char* base;
    py::ssize_t s0, s1;
    char kind;
    py::ssize_t size;
    explicit Reader(const py::array& a)
        : base(static_cast<const char*>(a.data())),
          s0(a.strides(0)),
          s1(a.strides(1)),
          kind(a.dtype().kind()),
          size(a.itemsize()) {}
    double operator()(size_t i, size_t c) const {
        const char* p = base + py::ssize_t(i) * s0 + py::ssize_t(c) * s1;
        switch (kind) {
            case 'f':
                return size == 4 ? double(*reinterpret_cast<const float*>(p)) : *reinterpret_cast<const double*>(p);
            case 'i':
                return size == 8   ? double(*reinterpret_cast<const int64_t*>(p))
                       : size == 4 ? double(*reinterpret_cast<const int32_t*>(p))
                       : size == 2 ? double(*reinterpret_cast<const int16_t*>(p))
                                   : double(*reinterpret_cast<const int8_t*>(p));
            default:
                return size == 8   ? double(*reinterpret_cast<const uint64_t*>(p))
                       : size == 4 ? double(*reinterpret_cast<const uint32_t*>(p))
                       : size == 2 ? double(*reinterpret_cast<const uint16_t*>(p))
                                   : double(*reinterpret_cast<const uint8_t*>(p));
        }
    }
    Vec3 vec3(size_t i) const { return {float((*this)(i, 0)), float((*this)(i, 1)), float((*this)(i, 2))}; }
};

/// An (N, 3) array of points, read into Vec3s.
std::vector<Vec3> read_points(const py::handle& obj, const char* name) {
    const py::array a = as_array(obj, name);
    const size_t n = check_rows(a, name, 3, "fiu");
    std::vector<Vec3> out(n);
    const Reader r(a);
    for (size_t i = 0; i < n; ++i) out[i] = r.vec3(i);
    return out;
}

/// Rays from origins and directions (each (N, 3)) and a common window, packed
/// on `threads` workers (0 = every core).
std::vector<Ray> read_rays(const py::handle& origins, const py::handle& directions, double tmin, double tmax,
                           unsigned threads) {
    const py::array o = as_array(origins, "origins"), d = as_array(directions, "directions");
    const size_t n = check_rows(o, "origins", 3, "fiu");
    const size_t nd = check_rows(d, "directions", 3, "fiu");
    if (nd != n)
        throw py::value_error("directions: expected an array of shape (" + std::to_string(n) +
                              ", 3) like origins, got " + shape_of(d));
    if (std::isnan(tmin) || std::isnan(tmax) || tmin > tmax)
        throw py::value_error("tmin, tmax: expected tmin <= tmax, got " + std::to_string(tmin) + ", " +
                              std::to_string(tmax));
    std::vector<Ray> rays(n);
    const Reader ro(o), rd(d);
    const float lo = float(tmin), hi = float(tmax);
    {
        py::gil_scoped_release release;
        with_threads(threads, [&] {
            parallel_for(n, 4096, [&](size_t b, size_t e) {
                for (size_t i = b; i < e; ++i) rays[i] = {ro.vec3(i), lo, rd.vec3(i), hi};
            });
        });
    }
    return rays;
}

template <class T>
py::array_t<T> vector_array(size_t n) {
    return py::array_t<T>(py::ssize_t(n));
}

py::array_t<float> vec3_array(size_t n) {
    return py::array_t<float>({py::ssize_t(n), py::ssize_t(3)});
}

/// A scene and the structure built over it.
class PyScene {
public:
    explicit PyScene(Scene scene) : scene_(std::move(scene)) {}

    static PyScene from_arrays(const py::handle& vertices, const py::handle& faces) {
        const py::array v = as_array(vertices, "vertices"), f = as_array(faces, "faces");
        const size_t nv = check_rows(v, "vertices", 3, "fiu");
        const size_t nf = check_rows(f, "faces", 3, "iu");
        Scene s;
        s.name = "arrays";
        s.positions.resize(nv);
        const Reader rv(v), rf(f);
        for (size_t i = 0; i < nv; ++i) {
            s.positions[i] = rv.vec3(i);
            if (!is_finite(s.positions[i]))
                throw py::value_error("vertices: row " + std::to_string(i) + " is not finite");
        }
        s.indices.resize(nf);
        for (size_t i = 0; i < nf; ++i)
            for (size_t c = 0; c < 3; ++c) {
                const double id = rf(i, c);
                if (!(id >= 0 && id < double(nv)))
                    throw py::value_error("faces: index " + whole(id) + " in row " + std::to_string(i) +
                                          " is out of range for " + std::to_string(nv) + " vertices");
                s.indices[i][c] = uint32_t(id);
            }
        return PyScene(std::move(s));
    }

    static PyScene from_file(const std::string& path) {
        try {
            py::gil_scoped_release release;
            return PyScene(load_scene(path));
        } catch (const InputError& e) {
            throw py::value_error(e.what());
        }
    }

    void build(const std::string& accel, const std::string& quality, const py::dict& params, unsigned threads) {
        AccelConfig config;
        try {
            config.quality = parse_quality(quality);
        } catch (const std::invalid_argument&) {
            throw py::value_error("quality: expected low, medium or high, got '" + quality + "'");
        }
        for (const auto& [key, value] : params) {
            py::object v = py::reinterpret_borrow<py::object>(value);
            if (py::isinstance<py::bool_>(v))
                config.params[py::str(key)] = v.cast<bool>() ? "on" : "off";
            else
                config.params[py::str(key)] = std::string(py::str(v));
        }
        auto built = std::make_shared<Built>();
        built->name = accel;
        try {
            py::gil_scoped_release release;
            with_threads(threads, [&] { built->accel = build_accel(accel, scene_, config); });
        } catch (const std::invalid_argument& e) {
            throw py::value_error(std::string("build: ") + e.what());
        } catch (const InputError& e) {
            throw py::value_error(std::string("build: ") + e.what());
        }
        built_ = std::move(built);  // under the GIL; a trace still running keeps the old one alive
    }

    py::array_t<float> intersect(const py::handle& origins, const py::handle& directions, double tmin, double tmax,
                                 unsigned threads) const {
        const std::vector<Ray> rays = read_rays(origins, directions, tmin, tmax, threads);
        return trace_closest(rays, threads);
    }

    /// Traces (N, 8) float32 ray records (org, tmin, dir, tmax): in place when C-contiguous.
    py::array_t<float> intersect_records(const py::handle& records, unsigned threads) const {
        const py::array a = as_array(records, "rays");
        check_rows(a, "rays", 8, "f");
        if (a.dtype().kind() != 'f' || a.itemsize() != 4 || !(a.flags() & py::array::c_style))
            throw py::type_error("rays: expected a C-contiguous float32 array of shape (N, 8)");
        const std::span<const Ray> rays(static_cast<const Ray*>(a.data()), size_t(a.shape(0)));
        return trace_closest(rays, threads);
    }

    py::array_t<bool> occluded(const py::handle& origins, const py::handle& directions, double tmin, double tmax,
                               unsigned threads) const {
        const std::vector<Ray> rays = read_rays(origins, directions, tmin, tmax, threads);
        const std::shared_ptr<Built> b = built();
        const Accel& accel = *b->accel;
        auto out = vector_array<bool>(rays.size());
        bool* o = out.mutable_data();
        {
            py::gil_scoped_release release;
            std::vector<Hit> hits(rays.size());
            with_threads(threads, [&] { accel.occluded(rays, hits); });
            for (size_t i = 0; i < rays.size(); ++i) o[i] = hits[i].is_hit();
        }
        return out;
    }

    py::tuple all_hits(const py::handle& origins, const py::handle& directions, double tmin, double tmax,
                       const py::object& max_hits, unsigned threads) {
        const std::vector<Ray> rays = read_rays(origins, directions, tmin, tmax, threads);
        size_t cap = 0;
        if (!max_hits.is_none()) {
            const int64_t m = max_hits.cast<int64_t>();
            if (m < 1) throw py::value_error("max_hits: expected None or a positive integer, got " + std::to_string(m));
            cap = size_t(m);
        }
        const std::shared_ptr<Built> b = built();
        const SceneQueries& q = queries(*b);
        HitList list;
        {
            py::gil_scoped_release release;
            with_threads(threads, [&] { list = q.all_hits(rays, cap); });
        }
        auto offsets = vector_array<uint64_t>(list.offsets.size());
        std::copy(list.offsets.begin(), list.offsets.end(), offsets.mutable_data());
        auto ray_index = vector_array<uint32_t>(list.hits.size());
        uint32_t* ri = ray_index.mutable_data();
        for (size_t i = 0; i + 1 < list.offsets.size(); ++i)
            for (uint64_t k = list.offsets[i]; k < list.offsets[i + 1]; ++k) ri[k] = uint32_t(i);
        py::array_t<float> hits({py::ssize_t(list.hits.size()), py::ssize_t(4)});
        std::memcpy(hits.mutable_data(), list.hits.data(), list.hits.size() * sizeof(Hit));
        return py::make_tuple(offsets, ray_index, hits);
    }

    py::array_t<uint32_t> count_intersections(const py::handle& origins, const py::handle& directions, double tmin,
                                              double tmax, unsigned threads) {
        const std::vector<Ray> rays = read_rays(origins, directions, tmin, tmax, threads);
        const std::shared_ptr<Built> b = built();
        const SceneQueries& q = queries(*b);
        std::vector<uint32_t> counts;
        {
            py::gil_scoped_release release;
            with_threads(threads, [&] { counts = q.count_hits(rays); });
        }
        auto out = vector_array<uint32_t>(counts.size());
        std::copy(counts.begin(), counts.end(), out.mutable_data());
        return out;
    }

    py::tuple closest_points(const py::handle& points, unsigned threads) {
        const std::vector<Vec3> p = read_points(points, "points");
        const std::shared_ptr<Built> b = built();
        const SceneQueries& q = queries(*b);
        std::vector<SurfacePoint> found;
        {
            py::gil_scoped_release release;
            with_threads(threads, [&] { found = q.closest_points(p); });
        }
        auto point = vec3_array(found.size());
        auto distance = vector_array<float>(found.size());
        auto prim = vector_array<uint32_t>(found.size());
        auto u = vector_array<float>(found.size()), v = vector_array<float>(found.size());
        float* pp = point.mutable_data();
        for (size_t i = 0; i < found.size(); ++i) {
            pp[3 * i] = found[i].point.x;
            pp[3 * i + 1] = found[i].point.y;
            pp[3 * i + 2] = found[i].point.z;
            distance.mutable_data()[i] = found[i].distance;
            prim.mutable_data()[i] = found[i].prim;
            u.mutable_data()[i] = found[i].u;
            v.mutable_data()[i] = found[i].v;
        }
        return py::make_tuple(point, distance, prim, u, v);
    }

    py::array_t<bool> contains(const py::handle& points, unsigned threads) {
        const std::vector<Vec3> p = read_points(points, "points");
        const std::shared_ptr<Built> b = built();
        const SceneQueries& q = queries(*b);
        std::vector<uint8_t> inside;
        {
            py::gil_scoped_release release;
            with_threads(threads, [&] { inside = q.contains(p); });
        }
        auto out = vector_array<bool>(inside.size());
        std::copy(inside.begin(), inside.end(), out.mutable_data());
        return out;
    }

    /// The unit geometric normal of each triangle id in `prims` (zero for MISS).
    py::array_t<float> face_normals(
        const py::array_t<uint32_t, py::array::c_style | py::array::forcecast>& prims) const {
        const size_t n = size_t(prims.size());
        auto out = vec3_array(n);
        const uint32_t* p = prims.data();
        float* o = out.mutable_data();
        for (size_t i = 0; i < n; ++i) {
            if (p[i] != kInvalidPrim && p[i] >= scene_.size())
                throw py::value_error("prims: triangle " + std::to_string(p[i]) + " is out of range for " +
                                      std::to_string(scene_.size()) + " triangles");
            const Vec3 nrm = p[i] == kInvalidPrim ? Vec3{0, 0, 0} : normalize(scene_.triangle(p[i]).normal());
            o[3 * i] = nrm.x;
            o[3 * i + 1] = nrm.y;
            o[3 * i + 2] = nrm.z;
        }
        return out;
    }

    py::dict stats() const {
        py::dict d;
        d["triangles"] = scene_.size();
        d["vertices"] = scene_.positions.size();
        d["accel"] = built_ ? py::object(py::str(built_->name)) : py::none();
        if (built_) {
            const AccelStats s = built_->accel->stats();
            d["build_ms"] = s.build_ms;
            d["memory_bytes"] = s.memory_bytes;
            py::dict figures;
            for (const auto& [name, value] : s.figures) figures[py::str(name)] = value;
            d["figures"] = figures;
        }
        return d;
    }

    py::array_t<float> vertices() const {
        auto out = vec3_array(scene_.positions.size());
        std::memcpy(out.mutable_data(), scene_.positions.data(), scene_.positions.size() * sizeof(Vec3));
        return out;
    }
    py::array_t<uint32_t> faces() const {
        py::array_t<uint32_t> out({py::ssize_t(scene_.size()), py::ssize_t(3)});
        std::memcpy(out.mutable_data(), scene_.indices.data(), scene_.size() * sizeof(scene_.indices[0]));
        return out;
    }
    size_t size() const { return scene_.size(); }
    const Scene& scene() const { return scene_; }

private:
    /// A built structure and, made on first use, its queries. Calls hold it by a
    /// shared_ptr taken under the GIL, so that build() from another Python thread
    /// replaces it without pulling it from under a running trace.
    struct Built {
        std::string name;
        std::unique_ptr<Accel> accel;
        std::unique_ptr<SceneQueries> queries;
    };

    std::shared_ptr<Built> built() const {
        if (!built_) throw py::value_error("scene: not built; call scene.build(accel=...) first");
        return built_;
    }
    /// Made under the GIL, so once per structure.
    const SceneQueries& queries(Built& b) const {
        if (!b.queries) b.queries = std::make_unique<SceneQueries>(scene_, *b.accel);
        return *b.queries;
    }

    /// The closest hits as an (N, 4) float32 array of Hit records (t, prim's bits, u, v), traced in place.
    py::array_t<float> trace_closest(std::span<const Ray> rays, unsigned threads) const {
        const std::shared_ptr<Built> b = built();
        const Accel& accel = *b->accel;
        py::array_t<float> out({py::ssize_t(rays.size()), py::ssize_t(4)});
        const std::span<Hit> hits(reinterpret_cast<Hit*>(out.mutable_data()), rays.size());
        {
            py::gil_scoped_release release;
            with_threads(threads, [&] { accel.intersect(rays, hits); });
        }
        return out;
    }

    Scene scene_;
    std::shared_ptr<Built> built_;
};

/// Pinhole camera rays through pixel centres, row-major from the top-left.
py::tuple camera_rays(const py::handle& eye, const py::handle& look_at, const py::handle& up, double fov, int width,
                      int height) {
    auto vec = [](const py::handle& obj, const char* name) {
        const py::array a = as_array(obj, name);
        if (std::string("fiu").find(a.dtype().kind()) == std::string::npos)
            throw py::type_error(std::string(name) + ": expected 3 numbers, got dtype " +
                                 std::string(py::str(a.dtype())));
        if (a.ndim() != 1 || a.shape(0) != 3)
            throw py::value_error(std::string(name) + ": expected 3 numbers, got shape " + shape_of(a));
        const py::array_t<double, py::array::forcecast> d(a);
        return Vec3{float(d.at(0)), float(d.at(1)), float(d.at(2))};
    };
    Camera camera;
    camera.view = {vec(eye, "eye"), vec(look_at, "look_at"), vec(up, "up"), float(fov)};
    camera.width = width;
    camera.height = height;
    std::vector<Ray> rays;
    try {
        rays = primary_rays(camera);
    } catch (const std::invalid_argument& e) {
        throw py::value_error(std::string("camera_rays: ") + e.what());
    }
    auto origins = vec3_array(rays.size()), directions = vec3_array(rays.size());
    float *po = origins.mutable_data(), *pd = directions.mutable_data();
    for (size_t i = 0; i < rays.size(); ++i)
        for (int c = 0; c < 3; ++c) {
            po[3 * i + size_t(c)] = rays[i].org[c];
            pd[3 * i + size_t(c)] = rays[i].dir[c];
        }
    return py::make_tuple(origins, directions);
}

py::dict view_dict(const View& v) {
    py::dict d;
    d["eye"] = py::make_tuple(v.eye.x, v.eye.y, v.eye.z);
    d["look_at"] = py::make_tuple(v.look_at.x, v.look_at.y, v.look_at.z);
    d["up"] = py::make_tuple(v.up.x, v.up.y, v.up.z);
    d["fov"] = v.fov_deg;
    return d;
}

}  // namespace

PYBIND11_MODULE(_raysift, m) {
    m.doc() = "raysift's spatial index structures for ray tracing (the compiled part of the raysift package)";
    const double inf = std::numeric_limits<double>::infinity();
    py::class_<PyScene>(m, "Scene")
        .def(py::init(&PyScene::from_arrays), py::arg("vertices"), py::arg("faces"))
        .def(py::init(&PyScene::from_file), py::arg("path"))
        .def("build", &PyScene::build, py::arg("accel") = "bvh8", py::arg("quality") = "medium",
             py::arg("params") = py::dict(), py::arg("threads") = 0u)
        .def("intersect", &PyScene::intersect, py::arg("origins"), py::arg("directions"), py::arg("tmin") = 0.0,
             py::arg("tmax") = inf, py::arg("threads") = 0u)
        .def("intersect_records", &PyScene::intersect_records, py::arg("rays"), py::arg("threads") = 0u)
        .def("occluded", &PyScene::occluded, py::arg("origins"), py::arg("directions"), py::arg("tmin") = 0.0,
             py::arg("tmax") = inf, py::arg("threads") = 0u)
        .def("all_hits", &PyScene::all_hits, py::arg("origins"), py::arg("directions"), py::arg("tmin") = 0.0,
             py::arg("tmax") = inf, py::arg("max_hits") = py::none(), py::arg("threads") = 0u)
        .def("count_intersections", &PyScene::count_intersections, py::arg("origins"), py::arg("directions"),
             py::arg("tmin") = 0.0, py::arg("tmax") = inf, py::arg("threads") = 0u)
        .def("closest_points", &PyScene::closest_points, py::arg("points"), py::arg("threads") = 0u)
        .def("contains", &PyScene::contains, py::arg("points"), py::arg("threads") = 0u)
        .def("face_normals", &PyScene::face_normals, py::arg("prims"))
        .def("stats", &PyScene::stats)
        .def("default_view", [](const PyScene& s) { return view_dict(default_view(s.scene())); })
        .def_property_readonly("vertices", &PyScene::vertices)
        .def_property_readonly("faces", &PyScene::faces)
        .def("__len__", &PyScene::size);
    m.def("camera_rays", &camera_rays, py::arg("eye"), py::arg("look_at"), py::arg("up"), py::arg("fov"),
          py::arg("width"), py::arg("height"));
    m.def("structures", [] {
        py::list names;
        for (const AccelInfo& info : accel_registry()) names.append(info.name);
        return names;
    });
}
