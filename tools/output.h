// What the commands print: one JSON object per line when stdout is a file or
// a pipe, an aligned table when it is a terminal (--json / --table force
// either), a progress line on stderr for long steps when stderr is a
// terminal, and a description of the machine for benchmark records.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

namespace raysift::cli {

using Json = nlohmann::ordered_json;

bool stdout_is_terminal();
bool stderr_is_terminal();

/// Prints one compact JSON object and a newline on stdout.
void print_json_line(const Json& j);

/// x rounded to `digits` decimals, so that records stay readable.
double rounded(double x, int digits);

/// Table or JSON lines, as flags and the terminal decide.
struct OutputChoice {
    bool force_json = false, force_table = false;
    bool table() const { return force_table || (!force_json && stdout_is_terminal()); }
};

/// A text table with a header row; numbers are right-aligned.
class Table {
public:
    explicit Table(std::vector<std::string> header) : header_(std::move(header)) {}
    void add(std::vector<std::string> row) { rows_.push_back(std::move(row)); }
    void print() const;

private:
    std::vector<std::string> header_;
    std::vector<std::vector<std::string>> rows_;
};

/// "12.3" style formatting for table cells.
std::string fixed(double x, int digits);

/// The CPU model (from /proc/cpuinfo) and the worker count the current scope may use.
struct Machine {
    std::string cpu;
    unsigned threads = 0;
};
Machine this_machine();

/// A progress line on stderr ("\r[bench] scene accel: tracing diffuse 3/5"):
/// shown only when stderr is a terminal and only once the task has run for
/// about a second, refreshed from a background thread, cleared on destruction.
class Progress {
public:
    explicit Progress(std::string command);
    ~Progress();
    Progress(const Progress&) = delete;
    Progress& operator=(const Progress&) = delete;

    void set(const std::string& message);
    /// Takes the line off the terminal (before printing results); the next set() shows it again.
    void clear();

private:
    void loop();

    std::string prefix_;
    bool enabled_;
    std::chrono::steady_clock::time_point start_;
    std::mutex mutex_;
    std::condition_variable wake_;
    std::string message_;
    bool changed_ = false, stop_ = false, shown_ = false;
    std::thread thread_;
};

}  // namespace raysift::cli
