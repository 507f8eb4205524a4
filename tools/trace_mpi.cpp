// raysift trace under mpirun: data-parallel ray forwarding with one part of
// the scene per rank (accel/data_parallel.h). Every rank partitions the
// scene the same way, keeps only its own part and builds its structure over
// it; each rank takes the rays that enter its part first; then, round by
// round, every rank traces the rays it holds as one batch and sends each
// ray on to the next part on its route (MPI_Alltoallv), until no rank holds
// a ray. Rank 0 gathers the hits, in ray order.
#include "trace_mpi.h"

#include <mpi.h>

#include <chrono>
#include <stdexcept>

#include "accel/data_parallel.h"

namespace raysift::cli {

namespace {

/// Sends every rank its rays; returns the rays this rank receives.
std::vector<TravellingRay> send_on(const std::vector<std::vector<TravellingRay>>& outgoing, int size) {
    const size_t ranks = size_t(size);
    std::vector<int> send_bytes(ranks), recv_bytes(ranks), send_at(ranks), recv_at(ranks);
    std::vector<TravellingRay> flat;
    for (int r = 0; r < size; ++r) {
        send_at[size_t(r)] = int(flat.size() * sizeof(TravellingRay));
        send_bytes[size_t(r)] = int(outgoing[size_t(r)].size() * sizeof(TravellingRay));
        flat.insert(flat.end(), outgoing[size_t(r)].begin(), outgoing[size_t(r)].end());
    }
    MPI_Alltoall(send_bytes.data(), 1, MPI_INT, recv_bytes.data(), 1, MPI_INT, MPI_COMM_WORLD);
    int total = 0;
    for (int r = 0; r < size; ++r) {
        recv_at[size_t(r)] = total;
        total += recv_bytes[size_t(r)];
    }
    std::vector<TravellingRay> incoming(size_t(total) / sizeof(TravellingRay));
    MPI_Alltoallv(flat.data(), send_bytes.data(), send_at.data(), MPI_BYTE, incoming.data(), recv_bytes.data(),
                  recv_at.data(), MPI_BYTE, MPI_COMM_WORLD);
    return incoming;
}

struct Finished {
    uint32_t id;
    Hit hit;
};

}  // namespace

DistributedTrace trace_over_ranks(const MpiSession& session, Scene scene, std::span<const Ray> rays, Query query,
                                  const std::string& accel_name, const AccelConfig& config) {
    const int rank = session.rank(), size = session.size();
    std::vector<ScenePart> parts = partition_scene(scene, size);
    scene = Scene();  // this rank keeps its own part only
    std::vector<BBox> bounds;
    for (const ScenePart& p : parts) bounds.push_back(p.bounds);
    ScenePart mine = std::move(parts[size_t(rank)]);
    parts.clear();
    const auto accel = mine.scene.empty() ? nullptr : build_accel(accel_name, mine.scene, config);

    DistributedTrace out;
    out.triangles = mine.scene.size();
    out.memory_bytes = accel ? accel->memory_bytes() : 0;
    out.build_ms = accel ? accel->build_ms() : 0;
    MPI_Barrier(MPI_COMM_WORLD);
    const auto start = std::chrono::steady_clock::now();
    std::vector<TravellingRay> held;
    std::vector<Finished> finished;
    for (size_t i = 0; i < rays.size(); ++i) {  // every rank reads the batch and takes the rays that start with it
        TravellingRay r{rays[i], Hit::miss(), uint32_t(i), -1};
        const int p = next_part(bounds, r, query);
        if (p == rank)
            held.push_back(r);
        else if (p < 0 && rank == 0)
            finished.push_back({r.id, r.hit});
    }
    for (;; ++out.rounds) {
        std::vector<std::vector<TravellingRay>> outgoing(static_cast<size_t>(size));
        if (!held.empty()) {
            const auto t0 = std::chrono::steady_clock::now();
            trace_in_part(mine, uint32_t(rank), *accel, query, held);
            out.trace_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            out.visits += held.size();
            for (TravellingRay& r : held) {
                const int to = next_part(bounds, r, query);
                if (to < 0)
                    finished.push_back({r.id, r.hit});
                else
                    outgoing[size_t(to)].push_back(r);
                out.forwards += to >= 0;
            }
        }
        uint64_t moving = 0;
        for (const auto& o : outgoing) moving += o.size();
        MPI_Allreduce(MPI_IN_PLACE, &moving, 1, MPI_UINT64_T, MPI_SUM, MPI_COMM_WORLD);
        if (moving == 0) {
            ++out.rounds;
            break;
        }
        held = send_on(outgoing, size);
    }
    // Rank 0 gathers every finished ray's hit.
    const int mine_bytes = int(finished.size() * sizeof(Finished));
    const size_t ranks = size_t(size);
    std::vector<int> bytes(ranks), at(ranks);
    MPI_Gather(&mine_bytes, 1, MPI_INT, bytes.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
    int total = 0;
    for (int r = 0; r < size; ++r) {
        at[size_t(r)] = total;
        total += bytes[size_t(r)];
    }
    std::vector<Finished> all(rank == 0 ? size_t(total) / sizeof(Finished) : 0);
    MPI_Gatherv(finished.data(), mine_bytes, MPI_BYTE, all.data(), bytes.data(), at.data(), MPI_BYTE, 0,
                MPI_COMM_WORLD);
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (rank == 0) {
        if (all.size() != rays.size()) throw std::runtime_error("trace: a ray was lost between the ranks");
        out.hits.resize(rays.size());
        for (const Finished& f : all) out.hits[f.id] = f.hit;
    }
    // Every rank's figures to rank 0.
    const double mine_figures[6] = {double(out.triangles), double(out.memory_bytes), double(out.visits),
                                    double(out.forwards),  out.trace_seconds,        out.build_ms};
    std::vector<double> figures(rank == 0 ? size_t(size) * 6 : 0);
    MPI_Gather(mine_figures, 6, MPI_DOUBLE, figures.data(), 6, MPI_DOUBLE, 0, MPI_COMM_WORLD);
    for (int r = 0; rank == 0 && r < size; ++r) {
        const double* f = figures.data() + size_t(r) * 6;
        out.ranks.push_back({uint64_t(f[0]), uint64_t(f[1]), uint64_t(f[2]), uint64_t(f[3]), f[4], f[5]});
    }
    return out;
}

}  // namespace raysift::cli
