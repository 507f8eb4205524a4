// The command line's MPI session (mpi_session.h).
#include <mpi.h>
#include <sys/types.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <stdexcept>
#include <thread>

#include "mpi_session.h"

namespace raysift::cli {

namespace {

// What the SIGTERM handler needs, set before the job can be stopped.
char g_unfinished[4096] = {};
const char* g_stop_message = "";
/// Set once rank 0 ends the job itself: the exit status to end with.
volatile std::sig_atomic_t g_ending = 0;

void on_stopped(int) {
    if (g_ending) std::_Exit(int(g_ending));
    if (g_unfinished[0]) ::unlink(g_unfinished);
    [[maybe_unused]] const auto n = ::write(2, g_stop_message, std::strlen(g_stop_message));
    std::_Exit(1);
}

}  // namespace

bool mpi_launched() {
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
        if (std::getenv(v)) return true;
    return false;
}

MpiSession::MpiSession() {
    int provided = 0;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
    if (provided < MPI_THREAD_FUNNELED) {
        MPI_Finalize();
        throw std::runtime_error("MPI: the library does not allow a rank more than one thread");
    }
    // Where every rank runs, for ending a lost one.
    char name[MPI_MAX_PROCESSOR_NAME] = {};
    int length = 0;
    MPI_Get_processor_name(name, &length);
    std::vector<char> names(size_t(size_) * MPI_MAX_PROCESSOR_NAME);
    MPI_Allgather(name, MPI_MAX_PROCESSOR_NAME, MPI_CHAR, names.data(), MPI_MAX_PROCESSOR_NAME, MPI_CHAR,
                  MPI_COMM_WORLD);
    const long pid = long(::getpid());
    pids_.resize(size_t(size_));
    MPI_Allgather(&pid, 1, MPI_LONG, pids_.data(), 1, MPI_LONG, MPI_COMM_WORLD);
    for (int r = 0; r < size_; ++r) hosts_.emplace_back(names.data() + size_t(r) * MPI_MAX_PROCESSOR_NAME);
}

MpiSession::~MpiSession() {
    MPI_Finalize();
}

void MpiSession::end_without(const std::vector<int>& lost_ranks, int code) {
    for (int r : lost_ranks)
        if (hosts_[size_t(r)] != hosts_[size_t(rank_)]) abort(code);
    std::cout << std::flush;
    std::cerr << std::flush;
    g_ending = code;
    for (int r : lost_ranks) ::kill(pid_t(pids_[size_t(r)]), SIGKILL);
    std::this_thread::sleep_for(std::chrono::seconds(10));  // the launcher's SIGTERM comes first
    std::_Exit(code);
}

void MpiSession::on_launcher_stop(const char* message) {
    g_stop_message = message;
    std::signal(SIGTERM, on_stopped);
}

void MpiSession::set_unfinished_file(const std::string& path) {
    if (path.size() >= sizeof g_unfinished) return;
    std::memcpy(g_unfinished, path.c_str(), path.size() + 1);
}

void MpiSession::abort(int code) {
    std::cout << std::flush;
    std::cerr << std::flush;
    MPI_Abort(MPI_COMM_WORLD, code);
    std::_Exit(code);
}

}  // namespace raysift::cli
