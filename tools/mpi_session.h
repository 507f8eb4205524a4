// The command line's MPI session (in a build with MPI): initialisation and
// finalisation, where each rank runs, and the ways a job ends early — for
// raysift render's image-parallel farm and raysift trace's data-parallel
// ray forwarding.
#pragma once

#ifdef RAYSIFT_HAVE_MPI

#include <string>
#include <vector>

namespace raysift::cli {

/// True when an MPI launcher (mpirun) started this process.
bool mpi_launched();

/// MPI_Init_thread (MPI_THREAD_FUNNELED) on construction, MPI_Finalize on destruction.
class MpiSession {
public:
    MpiSession();
    ~MpiSession();
    MpiSession(const MpiSession&) = delete;
    MpiSession& operator=(const MpiSession&) = delete;
    int rank() const { return rank_; }
    int size() const { return size_; }
    /// Ends every rank at once, with `code` as the exit status.
    [[noreturn]] void abort(int code);
    /// Rank 0, after the lost ranks' work was done by the others: ends the
    /// job, whose lost ranks would never reach MPI_Finalize. A lost rank on
    /// this machine is killed, and the launcher then ends the job as for a
    /// rank that died; a lost rank elsewhere makes it MPI_Abort.
    [[noreturn]] void end_without(const std::vector<int>& lost_ranks, int code);

    /// When the launcher stops the job (a rank died) this process says
    /// `message` on stderr, removes the file named by set_unfinished_file,
    /// and exits with status 1.
    static void on_launcher_stop(const char* message);
    /// The file being written now, removed if the job is stopped ("" for none).
    static void set_unfinished_file(const std::string& path);

private:
    int rank_ = 0, size_ = 1;
    std::vector<long> pids_;          ///< each rank's process id
    std::vector<std::string> hosts_;  ///< each rank's processor name
};

}  // namespace raysift::cli

#endif
