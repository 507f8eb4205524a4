// The image-parallel renderer over MPI ranks (render_farm.h): every rank
// has loaded the world and built its structure; rank 0 keeps the work
// queue of (frame, tile) units and hands a unit to each rank that asks
// (demand-driven, so fast and slow ranks balance), renders units itself on
// a thread of its own, places the tiles that come back and writes each frame
// as its last tile arrives. Only rank 0's main thread and the other ranks'
// main threads call MPI (MPI_THREAD_FUNNELED).
//
// Messages, all with rank 0: rank 0 keeps two units assigned to each worker
// (8 bytes each); a worker sends each result as a header (the unit and its
// figures) followed by the tile's pixels, and rank 0 tops it up again, or
// sends -1 to stop once every unit is done and the worker holds none. A rank
// that holds a unit past the timeout is reported and its unit handed to
// the others; once every frame is written rank 0 ends the job, since the
// lost rank would never reach MPI_Finalize. A rank that dies makes the MPI
// launcher stop the job: frames already written stay whole on disk (and a
// restarted animation skips them), the rest are reported as not written.
#include <mpi.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "raysift/core/parallel.h"
#include "render_farm.h"

namespace raysift::cli {

namespace {

constexpr int kTagResult = 1, kTagPixels = 2, kTagAssign = 3;
/// Units a worker rank holds at once: one rendering, one waiting, so that it never waits for rank 0.
constexpr int kInFlight = 2;
/// A result header: unit, rays and trace seconds per kind, dropped samples, busy seconds.
constexpr size_t kHeader = 1 + 2 * kRayKinds + 2;

double seconds_now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// Waits for a request without spinning a core (Open MPI's blocking calls
/// poll): with several ranks per machine the cores belong to the renderers.
void wait_gently(MPI_Request& request, MPI_Status* status = MPI_STATUS_IGNORE) {
    for (int done = 0;;) {
        MPI_Test(&request, &done, status);
        if (done) return;
        std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
}

/// A rendered unit: its tile and the figures that travel in the header.
struct UnitResult {
    long long unit = -1;
    IntegratorResult result;
    double busy_seconds = 0;
};

std::array<double, kHeader> pack_header(const UnitResult& r) {
    std::array<double, kHeader> h{};
    h[0] = double(r.unit);
    for (size_t k = 0; k < kRayKinds; ++k) {
        h[1 + k] = double(r.result.kinds[k].rays);
        h[1 + kRayKinds + k] = r.result.kinds[k].trace_seconds;
    }
    h[1 + 2 * kRayKinds] = double(r.result.dropped);
    h[2 + 2 * kRayKinds] = r.busy_seconds;
    return h;
}

UnitResult unpack_header(const std::array<double, kHeader>& h) {
    UnitResult r;
    r.unit = (long long)h[0];
    for (size_t k = 0; k < kRayKinds; ++k) {
        r.result.kinds[k].rays = uint64_t(h[1 + k]);
        r.result.kinds[k].trace_seconds = h[1 + kRayKinds + k];
    }
    r.result.dropped = uint64_t(h[1 + 2 * kRayKinds]);
    r.busy_seconds = h[2 + 2 * kRayKinds];
    return r;
}

/// RAYSIFT_FAULT=hang:RANK:UNITS or die:RANK:UNITS makes rank RANK stop
/// answering, or end, after rendering UNITS units: the fault tests' way in.
struct Fault {
    enum Kind { none, hang, die } kind = none;
    int rank = -1;
    long long after = 0;
};

Fault fault_from_environment() {
    const char* text = std::getenv("RAYSIFT_FAULT");
    Fault f;
    if (!text || !*text) return f;
    char kind[8] = {};
    if (std::sscanf(text, "%7[a-z]:%d:%lld", kind, &f.rank, &f.after) != 3 ||
        (std::strcmp(kind, "hang") != 0 && std::strcmp(kind, "die") != 0))
        throw std::invalid_argument("RAYSIFT_FAULT: '" + std::string(text) +
                                    "' is not hang:RANK:UNITS or die:RANK:UNITS");
    f.kind = std::strcmp(kind, "hang") == 0 ? Fault::hang : Fault::die;
    return f;
}

void act_on_fault(const Fault& fault, int rank, long long units_done) {
    if (fault.kind == Fault::none || fault.rank != rank || units_done < fault.after) return;
    if (fault.kind == Fault::die) std::_Exit(9);
    for (;;) std::this_thread::sleep_for(std::chrono::seconds(1));
}

/// The units of the frames: frame-major, tiles row-major within a frame.
class UnitPlan {
public:
    UnitPlan(const Camera& camera, const std::vector<Frame>& frames, int tile_size)
        : camera_(camera), frames_(frames), tiles_(split_tiles(camera.width, camera.height, tile_size)) {}

    size_t count() const { return frames_.size() * tiles_.size(); }
    size_t tiles_per_frame() const { return tiles_.size(); }
    size_t frame_of(size_t unit) const { return unit / tiles_.size(); }
    const PixelRect& tile_of(size_t unit) const { return tiles_[unit % tiles_.size()]; }
    const Frame& frame(size_t f) const { return frames_[f]; }

    UnitResult render(const WorldRenderer& renderer, IntegratorOptions options, size_t unit) const {
        const auto start = std::chrono::steady_clock::now();
        Camera camera = camera_;
        const Frame& f = frames_[frame_of(unit)];
        camera.shutter_open = f.shutter_open;
        camera.shutter_close = f.shutter_close;
        options.region = tile_of(unit);
        options.on_pass = {};
        UnitResult r;
        r.unit = (long long)unit;
        r.result = renderer.render(camera, options);
        r.busy_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        return r;
    }

private:
    Camera camera_;
    const std::vector<Frame>& frames_;
    std::vector<PixelRect> tiles_;
};

/// Rank 0's frames as their tiles arrive; a frame is written when whole.
class FrameAssembly {
public:
    FrameAssembly(const UnitPlan& plan, const Camera& camera, float exposure)
        : plan_(plan),
          camera_(camera),
          exposure_(exposure),
          images_(plan.count() / std::max<size_t>(1, plan.tiles_per_frame())),
          missing_(images_.size(), plan.tiles_per_frame()) {}

    /// Places a unit's tile; writes its frame when it was the last.
    void place(size_t unit, const FloatImage& tile, FrameFigures& figures) {
        const size_t f = plan_.frame_of(unit);
        if (images_[f].pixels.empty()) images_[f] = FloatImage(camera_.width, camera_.height);
        place_tile(images_[f], plan_.tile_of(unit), tile);
        if (--missing_[f] > 0) return;
        MpiSession::set_unfinished_file(partial_path(plan_.frame(f).path));
        write_frame(plan_.frame(f).path, images_[f], exposure_);
        MpiSession::set_unfinished_file("");
        images_[f] = FloatImage();
        ++figures.written;
        if (images_.size() > 1)
            std::cerr << "[render] frame " << plan_.frame(f).index << " written: " << plan_.frame(f).path << "\n";
    }

private:
    const UnitPlan& plan_;
    const Camera& camera_;
    float exposure_;
    std::vector<FloatImage> images_;
    std::vector<size_t> missing_;
};

/// A worker rank: renders the units rank 0 assigns, in order, sending each
/// result back, until told to stop. Rank 0 keeps up to kInFlight units
/// assigned to each worker, so the next one is here before the last is done.
void serve_as_worker(int rank, const World& world, const Accel& accel, const IntegratorOptions& options,
                     const UnitPlan& plan, const Fault& fault) {
    const WorldRenderer renderer(world, accel);
    std::deque<long long> assigned;
    long long next = -1;
    MPI_Request request;
    MPI_Irecv(&next, 1, MPI_LONG_LONG, 0, kTagAssign, MPI_COMM_WORLD, &request);
    bool stop = false;
    for (long long units = 0;; ++units) {
        // Take every assignment that has come; wait for one when there is nothing to render.
        while (!stop) {
            int arrived = 0;
            if (assigned.empty()) {
                wait_gently(request);
                arrived = 1;
            } else {
                MPI_Test(&request, &arrived, MPI_STATUS_IGNORE);
            }
            if (!arrived) break;
            if (next < 0) {
                stop = true;  // sent only when none of this rank's units is left
                break;
            }
            assigned.push_back(next);
            MPI_Irecv(&next, 1, MPI_LONG_LONG, 0, kTagAssign, MPI_COMM_WORLD, &request);
        }
        if (assigned.empty()) return;
        const size_t unit = size_t(assigned.front());
        assigned.pop_front();
        act_on_fault(fault, rank, units);
        const UnitResult done = plan.render(renderer, options, unit);
        const auto header = pack_header(done);
        MPI_Send(header.data(), int(kHeader), MPI_DOUBLE, 0, kTagResult, MPI_COMM_WORLD);
        MPI_Send(done.result.image.pixels.data(), int(done.result.image.pixels.size() * 3), MPI_FLOAT, 0, kTagPixels,
                 MPI_COMM_WORLD);
    }
}

/// Rank 0: the queue, its own renderer thread and the frames.
class Dispatcher {
public:
    Dispatcher(int size, const World& world, const Accel& accel, const IntegratorOptions& options, const UnitPlan& plan,
               const FarmOptions& farm, const Fault& fault)
        : size_(size),
          renderer_(world, accel),
          options_(options),
          plan_(plan),
          fault_(fault),
          farm_timeout_(farm.rank_timeout),
          queue_(plan.count(), farm.rank_timeout),
          frames_(plan, world.camera, farm.exposure) {
        result_.ranks.resize(size_t(size));
    }

    FarmResult run() {
        // Every worker's first units go out before rank 0 takes a share of
        // its own, so each rank is given work however fast rank 0 renders.
        prime_workers();
        const unsigned threads = current_threads();
        std::thread local([this, threads] { with_threads(threads, [this] { render_here(); }); });
        try {
            serve();
        } catch (...) {
            stop_local_ = true;
            local.join();
            throw;
        }
        local.join();
        if (local_error_) std::rethrow_exception(local_error_);
        result_.lost_ranks = queue_.lost_workers();
        return std::move(result_);
    }

private:
    /// Rank 0's own share, taken from the same queue; its units never time out.
    void render_here() {
        try {
            for (long long units = 0; !stop_local_; ++units) {
                std::optional<size_t> unit;
                {
                    std::lock_guard lock(mutex_);
                    if (queue_.done()) return;
                    unit = queue_.next(0, seconds_now(), /*expires=*/false);
                }
                if (!unit) {
                    std::this_thread::sleep_for(std::chrono::milliseconds(1));
                    continue;
                }
                act_on_fault(fault_, 0, units);
                UnitResult r = plan_.render(renderer_, options_, *unit);
                std::lock_guard lock(mutex_);
                finished_.push_back({0, std::move(r)});
            }
        } catch (...) {
            std::lock_guard lock(mutex_);
            local_error_ = std::current_exception();
        }
    }

    void prime_workers() {
        std::lock_guard lock(mutex_);
        for (int r = 1; r < size_; ++r) feed(r);
    }

    void serve() {
        std::array<double, kHeader> header{};
        MPI_Request request = MPI_REQUEST_NULL;
        if (live_ > 0)
            MPI_Irecv(header.data(), int(kHeader), MPI_DOUBLE, MPI_ANY_SOURCE, kTagResult, MPI_COMM_WORLD, &request);
        for (;;) {
            bool progress = false;
            if (live_ > 0) {
                int arrived = 0;
                MPI_Status status;
                MPI_Test(&request, &arrived, &status);
                if (arrived) {
                    receive(status.MPI_SOURCE, unpack_header(header));
                    --assigned_[size_t(status.MPI_SOURCE)];
                    MPI_Irecv(header.data(), int(kHeader), MPI_DOUBLE, MPI_ANY_SOURCE, kTagResult, MPI_COMM_WORLD,
                              &request);
                    progress = true;
                }
            }
            std::vector<std::pair<int, UnitResult>> finished;
            {
                std::lock_guard lock(mutex_);
                for (const auto& lost : queue_.expire(seconds_now())) {
                    std::cerr << "raysift render: error: rank " << lost.worker << " held tile "
                              << lost.unit % plan_.tiles_per_frame() << " of frame "
                              << plan_.frame(plan_.frame_of(lost.unit)).index << " for more than " << farm_timeout_
                              << " s; the other ranks render it\n";
                    if (!stopped_[size_t(lost.worker)]) --live_;
                    stopped_[size_t(lost.worker)] = true;
                }
                for (int r = 1; r < size_; ++r) progress |= feed(r);
                finished.swap(finished_);
            }
            for (auto& [rank, r] : finished) record(rank, r);
            if (live_ == 0 && done_locked()) break;
            if (!progress && finished.empty()) std::this_thread::sleep_for(std::chrono::microseconds(200));
        }
        if (request != MPI_REQUEST_NULL) {
            MPI_Cancel(&request);
            MPI_Wait(&request, MPI_STATUS_IGNORE);
        }
    }

    /// Tops worker r up to kInFlight units, or stops it once every unit is
    /// done and it holds none; true when a message went out.
    bool feed(int r) {
        if (stopped_[size_t(r)]) return false;
        int& assigned = assigned_[size_t(r)];
        bool sent = false;
        while (assigned < kInFlight) {
            const auto unit = queue_.next(r, seconds_now());
            if (!unit) break;
            const long long next = (long long)*unit;
            MPI_Send(&next, 1, MPI_LONG_LONG, r, kTagAssign, MPI_COMM_WORLD);
            ++assigned;
            sent = true;
        }
        if (assigned == 0 && queue_.done()) {
            const long long stop = -1;
            MPI_Send(&stop, 1, MPI_LONG_LONG, r, kTagAssign, MPI_COMM_WORLD);
            stopped_[size_t(r)] = true;
            --live_;
            sent = true;
        }
        return sent;
    }

    bool done_locked() {
        std::lock_guard lock(mutex_);
        return queue_.done();
    }

    /// A header (and the pixels after it) from a worker rank.
    void receive(int rank, UnitResult r) {
        const PixelRect& tile = plan_.tile_of(size_t(r.unit));
        r.result.image = FloatImage(tile.width(), tile.height());
        MPI_Recv(r.result.image.pixels.data(), int(r.result.image.pixels.size() * 3), MPI_FLOAT, rank, kTagPixels,
                 MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        record(rank, r);
    }

    /// A unit's result, from any rank: its figures, and its tile when it is the first.
    void record(int rank, const UnitResult& r) {
        bool first;
        {
            std::lock_guard lock(mutex_);
            first = queue_.complete(size_t(r.unit));
        }
        RankFigures& rf = result_.ranks[size_t(rank)];
        ++rf.units;
        rf.busy_seconds += r.busy_seconds;
        for (const auto& k : r.result.kinds) rf.rays += k.rays;
        if (!first) return;
        result_.frames.add(r.result);
        frames_.place(size_t(r.unit), r.result.image, result_.frames);
    }

    int size_;
    const WorldRenderer renderer_;
    const IntegratorOptions& options_;
    const UnitPlan& plan_;
    const Fault& fault_;
    double farm_timeout_ = 0;
    std::mutex mutex_;
    WorkQueue queue_;
    std::vector<int> assigned_ = std::vector<int>(size_t(size_), 0);  ///< units each worker holds
    std::vector<bool> stopped_ = std::vector<bool>(size_t(size_), false);  ///< told to stop, or lost
    int live_ = size_ - 1;  ///< workers neither stopped nor lost
    std::vector<std::pair<int, UnitResult>> finished_;  ///< rank 0's own results, for the main thread
    std::atomic<bool> stop_local_{false};
    std::exception_ptr local_error_;
    FrameAssembly frames_;
    FarmResult result_;
};

}  // namespace

FarmResult render_frames_over_ranks(const MpiSession& session, const World& world, const Accel& accel,
                                    const IntegratorOptions& options, const std::vector<Frame>& all_frames,
                                    const FarmOptions& farm) {
    const Fault fault = fault_from_environment();
    // Rank 0 decides which frames are still to render; every rank plans the same units.
    std::vector<int> todo;
    if (session.rank() == 0)
        for (size_t f = 0; f < all_frames.size(); ++f)
            if (!farm.skip_written || !std::filesystem::exists(all_frames[f].path)) todo.push_back(int(f));
    int count = int(todo.size());
    MPI_Bcast(&count, 1, MPI_INT, 0, MPI_COMM_WORLD);
    todo.resize(size_t(count));
    MPI_Bcast(todo.data(), count, MPI_INT, 0, MPI_COMM_WORLD);
    std::vector<Frame> frames;
    for (int f : todo) frames.push_back(all_frames[size_t(f)]);
    const UnitPlan plan(world.camera, frames, farm.tile_size);
    MPI_Barrier(MPI_COMM_WORLD);  // every rank has built its structure: the units start together

    FarmResult result;
    if (session.rank() == 0) {
        MpiSession::on_launcher_stop(
            "raysift render: error: the MPI job was stopped before the render finished (a rank ended or was "
            "killed); frames already written are whole and kept, the others were not written\n");
        Dispatcher dispatcher(session.size(), world, accel, options, plan, farm, fault);
        result = dispatcher.run();
        result.frames.skipped = int(all_frames.size() - frames.size());
    } else {
        serve_as_worker(session.rank(), world, accel, options, plan, fault);
    }
    return result;
}

}  // namespace raysift::cli
