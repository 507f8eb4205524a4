// InputError: bad input at a boundary (a file, a flag, a value), with a
// one-line message that names the file and line where there is one. The
// command line prints what() and exits non-zero.
#pragma once

#include <stdexcept>
#include <string>

namespace raysift {

class InputError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
    /// "path: what" or "path:line: what".
    static InputError at(const std::string& path, const std::string& what, size_t line = 0) {
        std::string message = path;
        if (line) message.append(":").append(std::to_string(line));
        message.append(": ").append(what);
        return InputError(message);
    }
};

}  // namespace raysift
