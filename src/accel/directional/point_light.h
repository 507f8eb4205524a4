// PointLightAccel: what the light buffer and the last-occluder cache share
// (Haines and Greenberg, "The Light Buffer", IEEE CG&A 6(9), 1986). Both
// wrap a structure built by name through the registry (`base=bvh8`) and
// answer the occlusion rays that run from a surface to a point light
// themselves; every other ray goes to the base. The light is a parameter
// (`light=x,y,z`, built with the structure) or is found from a chunk whose
// rays all end at one point (built on first sight, up to kMaxLights).
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/directional/direction_cube.h"

namespace raysift::directional {

class PointLightAccel : public Accel {
public:
    /// Lights found from the rays that get their own state; rays towards others go to the base.
    static constexpr size_t kMaxLights = 4;

    PointLightAccel(const Scene& scene, const AccelConfig& config);
    ~PointLightAccel() override;

    bool counts_traversal() const override { return base_->counts_traversal(); }
    bool has_packets() const override { return false; }  // packets pass through to the base only
    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    /// What the wrapper keeps for one light.
    struct LightState {
        Vec3 light;
        virtual ~LightState() = default;
        virtual uint64_t memory_bytes() const = 0;
    };

protected:
    /// Builds the state of a light (called once per light, under a lock).
    virtual std::unique_ptr<LightState> make_state(const Vec3& light) const = 0;
    /// Traces the chunk's occlusion rays it can answer towards `state`'s light
    /// and sets handled[i] for them; the others go to the base.
    virtual void trace_towards(const LightState& state, std::span<const Ray> rays, std::span<Hit> hits,
                               TraversalCounters* counters, std::span<uint8_t> handled) const = 0;
    /// The wrapper's own figures (after the base's).
    virtual void add_figures(AccelStats&) const {}

    /// Builds the state of the `light=` parameter, if given; derived constructors call it last.
    void prepare();
    /// The lights built so far.
    std::span<const std::unique_ptr<LightState>> lights() const {
        return {lights_.data(), light_count_.load(std::memory_order_acquire)};
    }

    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const final;

    const Scene& scene_;
    std::unique_ptr<Accel> base_;

private:
    /// The state for the chunk's light, built on first sight; null when none.
    const LightState* state_for(std::span<const Ray> rays) const;
    void trace_base(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                    TraversalCounters* counters, std::span<const uint8_t> handled) const;

    std::optional<Vec3> param_light_;
    mutable std::mutex lights_mutex_;
    mutable std::vector<std::unique_ptr<LightState>> lights_;
    mutable std::atomic<size_t> light_count_{0};  ///< published entries of lights_
    mutable std::atomic<uint64_t> light_rays_{0}, base_rays_{0};
};

/// The parameters every point-light wrapper reads (base, light) besides its own.
AccelConfig base_config(const AccelConfig& config);

}  // namespace raysift::directional
