// The machine's memory figures behind the lower bounds of docs/bvh.md
// ("The physical limit"): the latency of one dependent load from a buffer of
// a given size (a pointer chase through a random cycle of cache lines, as
// lmbench's lat_mem_rd, so that every load waits on the one before, as a
// ray's node visits do), and the bandwidth of reading a large buffer.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <numeric>
#include <random>
#include <vector>

namespace {

struct alignas(64) Line {
    uint32_t next;
    uint32_t pad[15];
};

void BM_DependentLoad(benchmark::State& state) {
    const size_t lines = size_t(state.range(0)) / sizeof(Line);
    std::vector<uint32_t> order(lines);
    std::iota(order.begin(), order.end(), 0u);
    std::shuffle(order.begin() + 1, order.end(), std::mt19937(7));
    std::vector<Line> buf(lines);
    for (size_t i = 0; i < lines; ++i) buf[order[i]].next = order[(i + 1) % lines];  // one cycle through every line
    uint32_t at = 0;
    constexpr int kLoads = 4096;
    for (auto _ : state) {
        for (int k = 0; k < kLoads; ++k) at = buf[at].next;
        benchmark::DoNotOptimize(at);
    }
    state.SetItemsProcessed(int64_t(state.iterations()) * kLoads);  // items/s: dependent loads per second
}
BENCHMARK(BM_DependentLoad)->RangeMultiplier(4)->Range(16 << 10, 256 << 20);

void BM_ReadBandwidth(benchmark::State& state) {
    std::vector<uint32_t> buf(size_t(state.range(0)) / sizeof(uint32_t), 1u);
    for (auto _ : state) {
        uint32_t sum = 0;  // integer adds: the loop vectorises and waits on memory only
        for (uint32_t v : buf) sum += v;
        benchmark::DoNotOptimize(sum);
    }
    state.SetBytesProcessed(int64_t(state.iterations()) * state.range(0));
}
BENCHMARK(BM_ReadBandwidth)->Arg(256 << 20)->Unit(benchmark::kMillisecond);

}  // namespace
