// raysift compare: the agreement of two .hits files, ray by ray, as
// shared/spec/ray-files.md defines it (accel/agreement.h).
#include "cli.h"
#include "raysift/accel/agreement.h"
#include "raysift/core/error.h"
#include "raysift/io/ray_files.h"

namespace raysift::cli {

namespace {

struct CompareFlags {
    std::string a, b;
    bool occluded = false;
};

int run_compare(const CompareFlags& flags) {
    std::vector<Hit> a = read_hits(flags.a), b = read_hits(flags.b);
    if (a.size() != b.size())
        throw InputError::at(flags.b, "has " + std::to_string(b.size()) + " records but " + flags.a + " has " +
                                          std::to_string(a.size()));
    const Query query = flags.occluded ? Query::any : Query::closest;
    Agreement r = compare_hits(a, b, query);
    print_json_line({{"a", flags.a},
                     {"b", flags.b},
                     {"query", flags.occluded ? "any" : "closest"},
                     {"rays", r.rays},
                     {"agree", r.agree},
                     {"fraction", r.fraction()},
                     {"only_a_hits", r.only_a_hits},
                     {"only_b_hits", r.only_b_hits},
                     {"t_differs", r.t_differs}});
    return 0;
}

}  // namespace

void add_compare_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("compare", "Compare two .hits files ray by ray");
    auto flags = std::make_shared<CompareFlags>();
    cmd->add_option("a", flags->a, "first .hits file")->required();
    cmd->add_option("b", flags->b, "second .hits file")->required();
    cmd->add_flag("--occluded", flags->occluded, "the files answer occlusion queries: only hit or miss must match");
    cmd->callback([&run, flags] { run = [flags] { return run_compare(*flags); }; });
}

}  // namespace raysift::cli
