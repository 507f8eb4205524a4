// What the command line prints: JSON lines, tables, progress, the machine.
#include "output.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "raysift/core/parallel.h"

namespace raysift::cli {

bool stdout_is_terminal() {
    return isatty(STDOUT_FILENO) == 1;
}
bool stderr_is_terminal() {
    return isatty(STDERR_FILENO) == 1;
}

void print_json_line(const Json& j) {
    std::cout << j.dump() << '\n' << std::flush;
}

double rounded(double x, int digits) {
    if (!std::isfinite(x)) return x;
    double scale = std::pow(10.0, digits);
    return std::round(x * scale) / scale;
}

std::string fixed(double x, int digits) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*f", digits, x);
    return buf;
}

namespace {

/// A cell that reads as a number ("12.3", "-4", "0.85x", "12.3 (0.85x)").
bool looks_numeric(const std::string& s) {
    const char* p = s.c_str();
    char* end = nullptr;
    std::strtod(p, &end);
    return end != p;
}

}  // namespace

void Table::print() const {
    // A column is right-aligned when every cell in it is a number.
    std::vector<size_t> width(header_.size(), 0);
    std::vector<bool> numeric(header_.size(), !rows_.empty());
    for (size_t c = 0; c < header_.size(); ++c) width[c] = header_[c].size();
    for (const auto& row : rows_)
        for (size_t c = 0; c < row.size() && c < width.size(); ++c) {
            width[c] = std::max(width[c], row[c].size());
            numeric[c] = numeric[c] && looks_numeric(row[c]);
        }
    auto print_row = [&](const std::vector<std::string>& row) {
        std::string line;
        for (size_t c = 0; c < width.size(); ++c) {
            const std::string cell = c < row.size() ? row[c] : "";
            std::string pad(width[c] - std::min(width[c], cell.size()), ' ');
            line += (c ? "  " : "") + (numeric[c] ? pad + cell : cell + pad);
        }
        while (!line.empty() && line.back() == ' ') line.pop_back();
        std::cout << line << '\n';
    };
    print_row(header_);
    std::string rule;
    for (size_t c = 0; c < width.size(); ++c) rule += (c ? "  " : "") + std::string(width[c], '-');
    std::cout << rule << '\n';
    for (const auto& row : rows_) print_row(row);
    std::cout << std::flush;
}

Machine this_machine() {
    Machine m;
    std::ifstream in("/proc/cpuinfo");
    for (std::string line; std::getline(in, line);) {
        if (line.rfind("model name", 0) == 0) {
            auto colon = line.find(':');
            if (colon != std::string::npos) m.cpu = line.substr(line.find_first_not_of(" \t", colon + 1));
            break;
        }
    }
    if (m.cpu.empty()) m.cpu = "unknown CPU";
    m.threads = current_threads();
    return m;
}

Progress::Progress(std::string command)
    : prefix_("[" + std::move(command) + "] "),
      enabled_(stderr_is_terminal()),
      start_(std::chrono::steady_clock::now()) {
    if (enabled_) thread_ = std::thread([this] { loop(); });
}

Progress::~Progress() {
    if (!enabled_) return;
    {
        std::lock_guard lock(mutex_);
        stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
    if (shown_) std::cerr << "\r\033[K" << std::flush;
}

void Progress::set(const std::string& message) {
    if (!enabled_) return;
    std::lock_guard lock(mutex_);
    message_ = message;
    changed_ = true;
}

void Progress::clear() {
    if (!enabled_) return;
    std::lock_guard lock(mutex_);
    if (shown_) std::cerr << "\r\033[K" << std::flush;
    shown_ = changed_ = false;
}

void Progress::loop() {
    using namespace std::chrono_literals;
    std::unique_lock lock(mutex_);
    while (!stop_) {
        wake_.wait_for(lock, 100ms);
        if (stop_) break;
        // Short tasks stay silent: the line appears once the command has run for a second.
        if (!changed_ || std::chrono::steady_clock::now() - start_ < 1s) continue;
        std::cerr << "\r\033[K" << prefix_ << message_ << std::flush;
        changed_ = false;
        shown_ = true;
    }
}

}  // namespace raysift::cli
