// Scene bookkeeping: bounds, per-triangle boxes and centroids, concatenation.
#include "raysift/geometry/scene.h"

#include <stdexcept>
#include <string>

#include "raysift/core/parallel.h"

namespace raysift {

BBox Scene::bounds() const {
    BBox b;
    for (const auto& t : indices)
        for (uint32_t i : t) {
            b.extend(positions[i]);
            for (const auto& step : time_steps) b.extend(step[i]);
        }
    return b;
}

std::vector<BBox> Scene::triangle_bounds() const {
    std::vector<BBox> boxes(size());
    parallel_for(size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) boxes[i] = triangle(i).bbox();
    });
    return boxes;
}

std::vector<Vec3> Scene::triangle_centroids() const {
    std::vector<Vec3> c(size());
    parallel_for(size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) c[i] = triangle(i).centroid();
    });
    return c;
}

uint32_t Scene::add_triangle(const Vec3& a, const Vec3& b, const Vec3& c) {
    for (auto& step : time_steps) step.insert(step.end(), {a, b, c});
    auto base = static_cast<uint32_t>(positions.size());
    positions.insert(positions.end(), {a, b, c});
    indices.push_back({base, base + 1, base + 2});
    return static_cast<uint32_t>(indices.size() - 1);
}

void Scene::append(const Scene& other) {
    if (moving() && other.moving() && time_steps.size() != other.time_steps.size())
        throw std::invalid_argument("cannot join " + name + " (" + std::to_string(time_steps.size()) +
                                    " time steps) and " + other.name + " (" +
                                    std::to_string(other.time_steps.size()) + ")");
    if (!moving() && other.moving()) time_steps.assign(other.time_steps.size(), positions);
    if (moving()) {
        for (size_t k = 0; k < time_steps.size(); ++k) {
            const auto& from = other.moving() ? other.time_steps[k] : other.positions;
            time_steps[k].insert(time_steps[k].end(), from.begin(), from.end());
        }
    }
    auto base = static_cast<uint32_t>(positions.size());
    positions.insert(positions.end(), other.positions.begin(), other.positions.end());
    indices.reserve(indices.size() + other.indices.size());
    for (const auto& t : other.indices) indices.push_back({t[0] + base, t[1] + base, t[2] + base});
    if (!view) view = other.view;
}

}  // namespace raysift
