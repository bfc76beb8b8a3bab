#pragma once
// What merltool's commands act on: the settings of the global options, the
// current image, probe and estimate, and the process-wide shared stage
// (colour config, caches of basis, class model, probes and basis images,
// timings and the JSON report), which batch workers share.

#include "args.h"

#include <merlfit/merlfit.h>

#include <OpenImageIO/imagebuf.h>

#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace merltool {

/// Global options; they apply to the commands that follow them.
struct Settings {
    std::string colorconfig; ///< --colorconfig (empty: $OCIO, else bundled)
    std::string basis_spec = "builtin:synth"; ///< --basis
    std::vector<std::string> exclude; ///< --exclude (accumulates)
    int threads = 0; ///< --threads (0: all cores)
    int quality = merlfit::kDefaultQuality; ///< --quality
    int resolution = 0; ///< --resolution (0: the input map's, else 128)
    std::string cache_dir; ///< --cache / default_cache_dir(); empty = none
    int verbose = 0; ///< -v
    bool quiet = false; ///< -q
    bool runstats = false; ///< --runstats
    std::string json_path; ///< --json
    bool render_progress = true; ///< progress of render stages (off in parallel batch)
};

/// Per-item context of --batch (the tokens of output patterns).
struct BatchItem {
    bool active = false;
    int index = 0;
    std::string path; ///< the map as listed
    int count = 0; ///< maps in the batch's list (all shards)
};

/// What the uncertainty of an estimate fitted in this run needs: its maps,
/// their basis images, the class model and the options of the fit.
struct FitContext {
    std::vector<std::shared_ptr<const merlfit::BasisImages>> images;
    std::vector<merlfit::ReflectanceMap> maps;
    std::vector<std::string> names;
    std::shared_ptr<const merlfit::ClassModel> model;
    merlfit::EstimateOptions options;
    merlfit::Estimate estimate;
    std::shared_ptr<const merlfit::WeightPosterior> posterior; ///< on first use
};

/// The current estimate: weights and their provenance.
struct CurrentEstimate {
    bool valid = false;
    merlfit::EstimateRecord record;
    /// The basis it was fitted with in this process; null when read from a file
    /// (then the current --basis must match record's names and digest).
    std::shared_ptr<const merlfit::Basis> basis;
    /// The fit of this run (null when read from a file or made by --material).
    std::shared_ptr<FitContext> fit;
};

/// How the predicted σ of the current image is computed (-o :uncertainty=1).
struct SigmaSource {
    enum Kind { None, Fit, Relight, Directional } kind = None;
    int view = 0; ///< Fit: the map of the fit this image re-renders
    std::shared_ptr<const merlfit::Probe> probe; ///< Relight
    int quality = 0; ///< Relight
    /// Relight of a batch from basis images (batch_relight_images): those
    /// images and where the image's pixels lie among theirs; else null.
    std::shared_ptr<const merlfit::BasisImages> images;
    std::vector<uint32_t> rows;
    merlfit::Vec3 light{0, 0, 1}; ///< Directional
    double intensity = 0; ///< Directional
};

/// A --render whose image no command has needed yet: rendered by
/// realize_image() with the --resolution and --quality current then (SPEC §7).
struct PendingRender {
    std::string command; ///< "--render"
    std::string material; ///< name of what is rendered
    std::shared_ptr<const merlfit::Basis> basis;
    merlfit::MixtureWeights weights;
    std::shared_ptr<const merlfit::Probe> probe;
    std::string probe_spec;
    int quality = -1; ///< its own :quality=, else -1 (--quality when rendered)
    /// Geometry of the image current before it (null: none, 128 by default).
    std::shared_ptr<const merlfit::ReflectanceMap> base;
    std::string history; ///< Exif:ImageHistory of the image before it
};

/// The current image, as oiiotool's top of stack.
struct CurrentImage {
    bool valid = false;
    std::string name; ///< file it came from, or what made it
    OIIO::ImageBuf buf; ///< RGBA float in the working space (as read or rendered)
    /// Map view of `buf` (built on demand for -i, set directly for renders).
    bool has_map = false;
    merlfit::ReflectanceMap map;
    SigmaSource sigma;
    /// Set while the image is a --render not yet rendered (buf and map empty).
    std::shared_ptr<const PendingRender> pending;
};

/// A map read with -i, kept for --estimate:joint=1 with the probe current
/// when it was read (null: read before any --probe; the next one lights it).
struct PendingMap {
    CurrentImage image;
    std::shared_ptr<const merlfit::Probe> probe;
    std::string probe_spec;
};

class Shared;

/// One sequence of commands run left to right (the whole run, or one batch item).
struct State {
    Shared* shared = nullptr;
    Settings settings;
    BatchItem item;
    CurrentImage image;
    std::shared_ptr<const merlfit::Probe> probe;
    std::string probe_spec; ///< as given (builtin:NAME or path)
    CurrentEstimate estimate;
    std::vector<PendingMap> pending; ///< maps read since the last --estimate
    bool probe_unused = false; ///< the current probe lights no pending map
};

/// Process-wide, thread-safe: colour config, caches, timings, report.
class Shared {
public:
    explicit Shared(const Settings& settings);

    const merlfit::ColorContext& colors() const { return *m_colors; }
    /// Opens (or reuses) the basis of spec and exclude list; throws ToolError(Input).
    std::shared_ptr<const merlfit::Basis> basis(const std::string& command, const std::string& spec,
        const std::vector<std::string>& exclude, const Settings& settings);
    /// Loads (or reuses) a probe; throws ToolError (Input, or NoSignal for a black probe).
    std::shared_ptr<const merlfit::Probe> probe(const std::string& command, const std::string& spec,
        const merlfit::ProbeOptions& options, const Settings& settings);
    /// Builds (or reuses) the class model of a basis.
    std::shared_ptr<const merlfit::ClassModel> class_model(
        const std::string& command, const merlfit::Basis& basis, const Settings& settings);
    /// Renders (or reuses, across batch items) the basis images of a basis under a
    /// probe at a map's geometry (keyed by merlfit::basis_images_key).
    std::shared_ptr<const merlfit::BasisImages> basis_images(const std::string& command,
        const merlfit::Basis& basis, const merlfit::Probe& probe,
        const merlfit::ReflectanceMap& geometry, int quality, const Settings& settings,
        nlohmann::json* counts);

    /// Adds `seconds` to stage `name` (for --runstats and --json).
    void add_time(const std::string& name, double seconds);
    /// Stage timings in first-use order: (name, calls, seconds).
    struct Stage {
        std::string name;
        int calls = 0;
        double seconds = 0;
    };
    std::vector<Stage> stages() const;

    /// Warnings (printed unless -q, listed in --json).
    void warn(const Settings& settings, const std::string& command, const std::string& message);
    std::vector<std::string> warnings() const;

    /// Progress line on a terminal (stderr a tty, not -q, not in parallel batch):
    /// stage, percent, elapsed time and ETA, once the stage has run 1 s.
    void progress(const Settings& settings, const char* stage, double fraction);
    /// One line on stderr when it is not a terminal (farm logs), unless -q.
    void log_line(const Settings& settings, const std::string& line);
    void end_progress();
    void set_progress_enabled(bool on) { m_progress_enabled = on; }

    /// The command line of the run (Software and Exif:ImageHistory of outputs).
    void set_command_line(const std::string& line) { m_command_line = line; }
    const std::string& command_line() const { return m_command_line; }

    /// Appends to the run's report under `key` (an array).
    void report_append(const std::string& key, nlohmann::json value);
    /// Sets `key` of the run's report.
    void report_set(const std::string& key, nlohmann::json value);
    nlohmann::json report() const;

private:
    template <class T> struct Slot {
        std::mutex mutex;
        bool done = false;
        std::shared_ptr<const T> value;
        ToolError failure{ExitCode::Ok, "", ""};
    };
    template <class T>
    std::shared_ptr<Slot<T>> slot(
        std::map<std::string, std::shared_ptr<Slot<T>>>& table, const std::string& key);

    std::unique_ptr<merlfit::ColorContext> m_colors;
    mutable std::mutex m_mutex;
    std::map<std::string, std::shared_ptr<Slot<merlfit::Basis>>> m_bases;
    std::map<std::string, std::shared_ptr<Slot<merlfit::Probe>>> m_probes;
    std::map<std::string, std::shared_ptr<Slot<merlfit::ClassModel>>> m_models;
    std::map<std::string, std::shared_ptr<Slot<merlfit::BasisImages>>> m_images;
    std::vector<Stage> m_stages;
    std::vector<std::string> m_warnings;
    nlohmann::json m_report = nlohmann::json::object();
    std::string m_command_line;
    bool m_progress_enabled = true;
    bool m_progress_shown = false;
    double m_progress_last = -1;
    double m_progress_start = 0;
    std::string m_progress_stage;
};

/// Times a stage into Shared::add_time on destruction.
class StageTimer {
public:
    StageTimer(Shared& shared, std::string name);
    ~StageTimer();
    double seconds() const;

private:
    Shared& m_shared;
    std::string m_name;
    double m_start;
};

double now_seconds();
/// "3.2 s, ETA 4.1 s" for a stage `fraction` done after `elapsed` seconds.
std::string eta_text(double elapsed, double fraction);

} // namespace merltool
