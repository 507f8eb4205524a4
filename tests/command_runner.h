// Runs a shell command with its stdout and stderr captured in files, for
// the tests that drive the command line end to end.
#pragma once

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace raysift::test {

struct Outcome {
    int code = -1;  ///< the exit status, or 128 + the signal that ended it
    std::string out, err;
};

inline std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

/// Runs `command` through the shell, its output captured in `folder`/stdout.txt and stderr.txt.
inline Outcome run_captured(const std::string& command, const std::filesystem::path& folder) {
    const std::string out = (folder / "stdout.txt").string(), err = (folder / "stderr.txt").string();
    const int status = std::system((command + " >'" + out + "' 2>'" + err + "'").c_str());
    Outcome r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
}

}  // namespace raysift::test
