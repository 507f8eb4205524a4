// The raysift command line: one subcommand per task (list, rays, trace,
// compare, bench, render, stats), each in its own file. Every failure ends
// here as one line on stderr, "raysift <cmd>: error: <message>", with exit
// code 2 for a usage error (flags, values) and 1 for bad input or a failure.
#include <cstring>
#include <iostream>
#include <new>

#include "cli.h"
#include "raysift/core/error.h"

namespace {

/// The subcommand named on the command line, for the error prefix.
std::string command_name(const CLI::App& app, int argc, char** argv) {
    for (int i = 1; i < argc; ++i) {
        if (argv[i][0] == '-') continue;
        for (const CLI::App* sub : app.get_subcommands({}))
            if (sub->get_name() == argv[i]) return " " + sub->get_name();
        return "";
    }
    return "";
}

/// Folds a message onto one line, so that every error is exactly one line.
std::string one_line(std::string msg) {
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    while (!msg.empty() && msg.back() == ' ') msg.pop_back();
    return msg;
}

int fail(const std::string& command, const std::string& msg, int code) {
    std::cout << std::flush;
    std::cerr << "raysift" << command << ": error: " << one_line(msg) << std::endl;
    return code;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"raysift: spatial index structures for ray tracing, traced and compared on the same rays", "raysift"};
    app.require_subcommand(1, 1);
    app.set_version_flag("--version", "raysift 0.1.0");
    raysift::cli::Runner run;
    raysift::cli::add_list_command(app, run);
    raysift::cli::add_rays_command(app, run);
    raysift::cli::add_trace_command(app, run);
    raysift::cli::add_compare_command(app, run);
    raysift::cli::add_bench_command(app, run);
    raysift::cli::add_render_command(app, run);
    raysift::cli::add_stats_command(app, run);
    const std::string command = command_name(app, argc, argv);
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        return fail(command, e.what(), 2);
    } catch (const std::exception& e) {
        return fail(command, e.what(), 2);
    }
    try {
        return run ? run() : 0;
    } catch (const raysift::InputError& e) {
        return fail(command, e.what(), 1);
    } catch (const std::invalid_argument& e) {
        return fail(command, e.what(), 2);
    } catch (const std::bad_alloc&) {
        return fail(command, "out of memory", 1);
    } catch (const std::exception& e) {
        return fail(command, e.what(), 1);
    } catch (...) {
        return fail(command, "unknown failure", 1);
    }
}
