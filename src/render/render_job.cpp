// Frames, tiles and the work queue of a render cut into units (render_job.h).
#include "raysift/render/render_job.h"

#include <algorithm>
#include <limits>
#include <stdexcept>

namespace raysift {

namespace {

/// `pattern` with its last run of '#' replaced by `number`, zero-padded to the run's length.
std::string numbered(const std::string& pattern, int number) {
    const size_t last = pattern.find_last_of('#');
    if (last == std::string::npos) return pattern;
    size_t first = last;
    while (first > 0 && pattern[first - 1] == '#') --first;
    std::string digits = std::to_string(number);
    if (digits.size() < last + 1 - first) digits.insert(0, last + 1 - first - digits.size(), '0');
    return pattern.substr(0, first) + digits + pattern.substr(last + 1);
}

}  // namespace

std::vector<Frame> animation_frames(const std::string& pattern, int count, int first, int last, const Camera& camera) {
    if (count < 1) throw std::invalid_argument("frames: the count must be at least 1");
    if (first < 0 || last < first || last >= count)
        throw std::invalid_argument("frames: the range " + std::to_string(first) + ":" + std::to_string(last) +
                                    " is not within 0:" + std::to_string(count - 1));
    if (count > 1 && pattern.find('#') == std::string::npos)
        throw std::invalid_argument("frames: the output '" + pattern +
                                    "' needs a run of '#' for the frame number (e.g. frame-####.png)");
    std::vector<Frame> frames;
    for (int f = first; f <= last; ++f) {
        const float lo = float(f) / float(count), span = 1.0f / float(count);
        frames.push_back({f, lo + camera.shutter_open * span, std::min(1.0f, lo + camera.shutter_close * span),
                          count > 1 ? numbered(pattern, f) : pattern});
    }
    return frames;
}

std::vector<PixelRect> split_tiles(int width, int height, int size) {
    if (size < 1) throw std::invalid_argument("tiles: the tile size must be at least 1");
    std::vector<PixelRect> tiles;
    for (int y = 0; y < height; y += size)
        for (int x = 0; x < width; x += size)
            tiles.push_back({x, y, std::min(x + size, width), std::min(y + size, height)});
    return tiles;
}

void place_tile(FloatImage& image, const PixelRect& where, const FloatImage& tile) {
    for (int y = 0; y < where.height(); ++y)
        std::copy_n(&tile.at(0, y), size_t(where.width()), &image.at(where.x0, where.y0 + y));
}

WorkQueue::WorkQueue(size_t count, double timeout_seconds)
    : units_(count), remaining_(count), timeout_(timeout_seconds) {
    for (size_t u = count; u-- > 0;) queued_.push_back(u);
}

std::optional<size_t> WorkQueue::next(int worker, double now, bool expires) {
    if (lost(worker) || queued_.empty()) return std::nullopt;
    const size_t u = queued_.back();
    queued_.pop_back();
    units_[u].worker = worker;
    units_[u].deadline = expires ? now + timeout_ : std::numeric_limits<double>::infinity();
    return u;
}

bool WorkQueue::complete(size_t unit) {
    Unit& u = units_.at(unit);
    if (u.done) return false;
    if (u.worker < 0) queued_.erase(std::find(queued_.begin(), queued_.end(), unit));  // a late result
    u.done = true;
    u.worker = -1;
    --remaining_;
    return true;
}

std::vector<WorkQueue::Lost> WorkQueue::expire(double now) {
    std::vector<Lost> found;
    for (size_t i = 0; i < units_.size(); ++i) {
        Unit& u = units_[i];
        if (u.done || u.worker < 0 || now < u.deadline) continue;
        if (!lost(u.worker)) {
            lost_.push_back(u.worker);
            found.push_back({u.worker, i});
        }
        u.worker = -1;
        queued_.push_back(i);
    }
    return found;
}

bool WorkQueue::lost(int worker) const {
    return std::find(lost_.begin(), lost_.end(), worker) != lost_.end();
}

}  // namespace raysift
