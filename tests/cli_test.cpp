// The `pdemesh remesh` command as a user runs it: the binary, its exit codes, OUTDIR's contract
// (level_<k>.glb, manifest.json, report.json) and what it says on stderr.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/mesh_io.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cli_ = pdemesh::test::binary_dir() + "/pdemesh";
    if (!fs::exists(cli_)) GTEST_SKIP() << "pdemesh CLI is not built";
    root_ = fs::temp_directory_path() / ("pdemesh-cli-test-" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override {
    if (!root_.empty()) fs::remove_all(root_);
  }
  // Runs `pdemesh ARGS`; stdout and stderr are read back into stdout_text and stderr_text.
  int run(const std::string& args) {
    const fs::path out = root_ / "stdout.txt", err = root_ / "stderr.txt";
    const std::string cmd = "'" + cli_ + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
    const int rc = std::system(cmd.c_str());
    stdout_text = read_text(out);
    stderr_text = read_text(err);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }
  std::string cli_;
  fs::path root_;
  std::string stderr_text, stdout_text;
};

// An OBJ of a flat (n - 1) x (n - 1) grid of unit squares (vertex i + n j at (i, j, 0)), split
// alternately along their two diagonals (a straight path then crosses faces, not only edges).
std::string write_grid_obj(const fs::path& path, int n) {
  std::ofstream out(path);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) out << "v " << i << " " << j << " 0\n";
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      const int a = 1 + i + n * j, b = a + 1, c = a + n, d = c + 1;
      if ((i + j) % 2 == 0)
        out << "f " << a << " " << b << " " << d << "\nf " << a << " " << d << " " << c << "\n";
      else
        out << "f " << a << " " << b << " " << c << "\nf " << b << " " << d << " " << c << "\n";
    }
  return path.string();
}

TEST_F(CliTest, RemeshWritesTheDocumentedOutput) {
  const fs::path out = root_ / "out";
  ASSERT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --levels 2"), 0)
      << stderr_text;
  const json manifest = json::parse(read_text(out / "manifest.json"), nullptr, false);
  ASSERT_TRUE(manifest.is_object()) << "manifest.json is not JSON";
  ASSERT_EQ(manifest["levels"].size(), 3u);
  std::size_t base_faces = 0;
  for (const json& l : manifest["levels"]) {
    const int k = l["level"].get<int>();
    EXPECT_EQ(l["file"].get<std::string>(), "level_" + std::to_string(k) + ".glb");
    auto mesh = pdemesh::read_mesh_file((out / l["file"].get<std::string>()).string());
    ASSERT_TRUE(mesh.ok()) << l["file"];
    EXPECT_EQ(mesh->mesh.faces.size(), l["faces"].get<std::size_t>());
    if (k == 0) base_faces = l["faces"].get<std::size_t>();
    EXPECT_EQ(l["faces"].get<std::size_t>(), base_faces << (2 * k))
        << "level " << k << " is not 4^k base faces";
    EXPECT_GE(l["hausdorff_percent"].get<double>(), 0.0);
    EXPECT_GT(l["min_quality"].get<double>(), 0.0);
    EXPECT_GE(l["mean_quality"].get<double>(), l["min_quality"].get<double>());
  }
  const json report = json::parse(read_text(out / "report.json"), nullptr, false);
  ASSERT_TRUE(report.is_object());
  EXPECT_TRUE(report["stages"].is_array());
  EXPECT_EQ(report["decimation"]["base_faces"].get<std::size_t>(), base_faces);
  EXPECT_EQ(report["layout"]["non_disk_patches"].get<std::size_t>(), 0u);
  // Progress and the per-level figures are on stderr.
  EXPECT_NE(stderr_text.find("level 2:"), std::string::npos) << stderr_text;
  EXPECT_NE(stderr_text.find("mean Q"), std::string::npos) << stderr_text;
  EXPECT_EQ(stderr_text.find("note:"), std::string::npos) << stderr_text;
}

// The progressive stream beside the levels: named by the manifest, decoded by `pdemesh decode`.
TEST_F(CliTest, RemeshWritesTheStreamAndDecodeReadsItBack) {
  const fs::path out = root_ / "out";
  ASSERT_EQ(
      run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --levels 2 --fit normal"),
      0)
      << stderr_text;
  const json manifest = json::parse(read_text(out / "manifest.json"), nullptr, false);
  ASSERT_TRUE(manifest["stream"].is_object());
  EXPECT_EQ(manifest["stream"]["file"], "levels.pdms");
  const std::string stream = read_text(out / "levels.pdms");
  EXPECT_EQ(manifest["stream"]["bytes"].get<std::size_t>(), stream.size());
  std::size_t previous = 0;
  for (const json& l : manifest["levels"]) {
    const std::size_t end = l["stream_end"].get<std::size_t>();
    EXPECT_GT(end, previous);
    previous = end;
  }
  EXPECT_EQ(previous, stream.size());
  const std::string level1 = (root_ / "l1.obj").string();
  ASSERT_EQ(run("decode '" + (out / "levels.pdms").string() + "' --level 1 -o '" + level1 + "'"), 0)
      << stderr_text;
  auto mesh = pdemesh::read_mesh_file(level1);
  ASSERT_TRUE(mesh.ok());
  EXPECT_EQ(mesh->mesh.faces.size(), manifest["levels"][1]["faces"].get<std::size_t>());
  // A prefix cut inside level 2 holds levels 0-1: level 2 is refused with a clear code.
  {
    std::ofstream cut(root_ / "cut.pdms", std::ios::binary);
    cut.write(stream.data(),
              static_cast<std::streamsize>(manifest["levels"][1]["stream_end"].get<std::size_t>() + 3));
  }
  EXPECT_EQ(run("decode '" + (root_ / "cut.pdms").string() + "' --level 2 -o '" + level1 + "'"), 2);
  EXPECT_NE(stderr_text.find("stream_level_unavailable"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("decode '" + (out / "manifest.json").string() + "' -o '" + level1 + "'"), 2);
  EXPECT_NE(stderr_text.find("stream_bad_magic"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("decode '" + (root_ / "absent.pdms").string() + "' -o '" + level1 + "'"), 2);
  EXPECT_NE(stderr_text.find("stream_unreadable"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("decode '" + (out / "levels.pdms").string() + "'"), 2);
}

// A target the mesh cannot reach is not an error, but the user is told why the base is larger.
TEST_F(CliTest, RemeshSaysWhenTheBaseCannotReachTheTarget) {
  const fs::path out = root_ / "out";
  ASSERT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() +
                "' --levels 0 --base-faces 4 --no-metrics"),
            0)
      << stderr_text;
  const json report = json::parse(read_text(out / "report.json"), nullptr, false);
  ASSERT_TRUE(report.is_object());
  EXPECT_EQ(report["decimation"]["stop_reason"].get<std::string>(), "no_legal_collapse");
  EXPECT_GT(report["decimation"]["base_faces"].get<std::size_t>(), 4u);
  // The torus (genus 1) cannot have fewer than 14 triangles: the note says so, with the report's key.
  EXPECT_NE(stderr_text.find("note: the base stopped at"), std::string::npos) << stderr_text;
  EXPECT_NE(stderr_text.find("genus 1 has at least 14 triangles"), std::string::npos) << stderr_text;
  EXPECT_NE(stderr_text.find("decimation.target_missed"), std::string::npos) << stderr_text;
}

// --quantization sets Draco's position bits: more bits, positions closer to the unquantized level
// (every decoded vertex's distance to the nearest vertex of the uncompressed file), more bytes.
TEST_F(CliTest, RemeshQuantizationSetsThePositionPrecision) {
  auto level_2 = [&](const std::string& flags) {
    const fs::path out = root_ / ("out" + std::to_string(std::hash<std::string>{}(flags)));
    EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() +
                  "' --levels 2 --no-metrics " + flags),
              0)
        << stderr_text;
    auto mesh = pdemesh::read_mesh_file((out / "level_2.glb").string());
    EXPECT_TRUE(mesh.ok());
    return std::make_pair(mesh.ok() ? mesh->mesh : pdemesh::TriangleMesh{},
                          fs::file_size(out / "level_2.glb"));
  };
  const auto exact = level_2("--compression none");
  const auto coarse = level_2("--quantization 10");
  const auto fine = level_2("--quantization 24");
  ASSERT_EQ(coarse.first.positions.size(), exact.first.positions.size());
  ASSERT_EQ(fine.first.positions.size(), exact.first.positions.size());
  auto worst_offset = [&](const pdemesh::TriangleMesh& m) {
    double worst = 0;
    for (const pdemesh::Vec3& p : m.positions) {
      double nearest = 1e300;
      for (const pdemesh::Vec3& q : exact.first.positions)
        nearest = std::min(nearest, pdemesh::distance(p, q));
      worst = std::max(worst, nearest);
    }
    return worst;
  };
  EXPECT_LT(worst_offset(fine.first), 0.01 * worst_offset(coarse.first));
  EXPECT_GT(fine.second, coarse.second);
}

TEST_F(CliTest, RemeshBadInputAndOptionsExitTwoWithAMessage) {
  const fs::path out = root_ / "out";
  EXPECT_EQ(run("remesh '" + (root_ / "missing.obj").string() + "' -o '" + out.string() + "'"), 2);
  EXPECT_FALSE(stderr_text.empty());
  EXPECT_FALSE(fs::exists(out / "manifest.json"));

  const fs::path junk = root_ / "junk.glb";
  std::ofstream(junk, std::ios::binary) << "definitely not a glTF file";
  EXPECT_EQ(run("remesh '" + junk.string() + "' -o '" + out.string() + "'"), 2);
  EXPECT_FALSE(stderr_text.empty());

  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --levels 99"), 2);
  EXPECT_NE(stderr_text.find("levels"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --fit spline"), 2);
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --quantization 0"),
            2);
  EXPECT_NE(stderr_text.find("quantization"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --quantization 31"),
            2);
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "'"), 2);  // no -o
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --base-faces 2"),
            2);
  EXPECT_NE(stderr_text.find("invalid_base_faces"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() +
                "' --format obj --compression none"),
            2);
  EXPECT_NE(stderr_text.find("option_not_applicable"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --levels"), 2);
  EXPECT_NE(stderr_text.find("needs a value"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() + "' --levle 2"), 2);
  EXPECT_NE(stderr_text.find("unknown option --levle"), std::string::npos) << stderr_text;
  EXPECT_FALSE(fs::exists(out / "manifest.json"));
}

// --error-weight (docs/decisions/decimate.md, "quadric_weight"): on camelhead at 200 base faces,
// level 1 at 4.69 % Hausdorff with the paper's priority (0), 3.21 % with 0.9 (meshjudge, 50k samples;
// the manifest's figures are core/metrics.h's two-sided distance, within ~1.5 % of those). The report
// says the weight and level share used; a bad weight exits 2 with its code.
TEST_F(CliTest, RemeshErrorWeightBringsLevelOneCloser) {
  PDEMESH_SHARED_OR_SKIP(path, "original/camelhead/camelhead.off");
  const std::string common = "remesh '" + path + "' --levels 1 --base-faces 200 --format obj";
  double hausdorff[2] = {-1, -1};
  for (int i = 0; i < 2; ++i) {
    const fs::path out = root_ / ("w" + std::to_string(i));
    ASSERT_EQ(run(common + " -o '" + out.string() + "'" + (i == 1 ? " --error-weight 0.9" : "")), 0)
        << stderr_text;
    const json manifest = json::parse(read_text(out / "manifest.json"));
    ASSERT_EQ(manifest["levels"].size(), 2u);
    hausdorff[i] = manifest["levels"][1]["hausdorff_percent"].get<double>();
    const json decimation = json::parse(read_text(out / "report.json"))["decimation"];
    EXPECT_EQ(decimation["quadric_weight"].get<double>(), i == 1 ? 0.9 : 0.0);
    EXPECT_EQ(decimation["quadric_level_share"].get<double>(), i == 1 ? 0.4 : 0.0);
  }
  std::printf("camelhead level 1 hausdorff: error weight 0 %.3f %%, 0.9 %.3f %%\n", hausdorff[0],
              hausdorff[1]);
  EXPECT_LE(hausdorff[1], 0.85 * hausdorff[0]);
  EXPECT_LE(hausdorff[1], 3.6);

  EXPECT_EQ(run(common + " -o '" + (root_ / "bad").string() + "' --error-weight 1.5"), 2);
  EXPECT_NE(stderr_text.find("invalid_error_weight"), std::string::npos) << stderr_text;
}

// --format obj|ply writes level_<k>.<format> files that read back with the counts the manifest
// states; --levels=N works like --levels N; `pdemesh options --json` lists the same options.
TEST_F(CliTest, RemeshFormatsAndTheOptionTable) {
  for (const std::string format : {"obj", "ply"}) {
    const fs::path out = root_ / format;
    ASSERT_EQ(run("remesh '" + pdemesh::test::sample_model() + "' -o '" + out.string() +
                  "' --levels=1 --no-metrics --format " + format),
              0)
        << stderr_text;
    const json manifest = json::parse(read_text(out / "manifest.json"));
    ASSERT_EQ(manifest["levels"].size(), 2u);
    for (const json& l : manifest["levels"]) {
      EXPECT_EQ(l["file"], "level_" + std::to_string(l["level"].get<int>()) + "." + format);
      auto mesh = pdemesh::read_mesh_file((out / l["file"].get<std::string>()).string());
      ASSERT_TRUE(mesh.ok()) << l.dump();
      EXPECT_EQ(mesh->mesh.faces.size(), l["faces"].get<std::size_t>());
      EXPECT_EQ(mesh->mesh.positions.size(), l["vertices"].get<std::size_t>());
    }
    EXPECT_EQ(json::parse(read_text(out / "report.json"))["options"]["format"], format);
  }
  ASSERT_EQ(run("options --json"), 0);
  const json table = json::parse(stdout_text);
  std::vector<std::string> names;
  for (const json& o : table["options"]) names.push_back(o["name"]);
  EXPECT_EQ(names, (std::vector<std::string>{"levels", "base_faces", "fit", "format", "compression",
                                             "quantization", "textures", "texture_size", "tolerance",
                                             "feature_angle", "remove_handles", "error_weight"}));
  ASSERT_EQ(run("remesh --help"), 0);
  for (const json& o : table["options"])
    EXPECT_NE(stdout_text.find(o["flag"].get<std::string>()), std::string::npos);
}

}  // namespace

namespace {

// `pdemesh geodesic`, the diagnostic command of issue 4: on a flat grid the geodesic distance is
// the straight distance, and the traced path is as long.
TEST_F(CliTest, GeodesicJsonGivesDistancesAndPathsOnAFlatGrid) {
  const std::string grid = write_grid_obj(root_ / "grid.obj", 7);
  ASSERT_EQ(run("geodesic '" + grid + "' --source 0 --targets 48,17 --json"), 0) << stderr_text;
  EXPECT_EQ(stderr_text.find("renumbered"), std::string::npos) << stderr_text;
  const json j = json::parse(stdout_text, nullptr, false);
  ASSERT_TRUE(j.is_object()) << stdout_text;
  EXPECT_EQ(j["source"].get<int>(), 0);
  ASSERT_EQ(j["targets"].size(), 2u);
  const double expected[2] = {std::sqrt(72.0), std::sqrt(9.0 + 4.0)};  // (6, 6) and (3, 2)
  for (int k = 0; k < 2; ++k) {
    const json& t = j["targets"][k];
    EXPECT_EQ(t["vertex"].get<int>(), k == 0 ? 48 : 17);
    EXPECT_NEAR(t["distance"].get<double>(), expected[k], 1e-12 * expected[k]);
    EXPECT_NEAR(t["path_length"].get<double>(), expected[k], 1e-12 * expected[k]);
    EXPECT_GE(t["path_points"].get<int>(), 2);
  }
  EXPECT_GT(j["seconds"].get<double>(), 0.0);
  EXPECT_EQ(j["vertices"].get<int>(), 49);
  EXPECT_EQ(j["faces"].get<int>(), 72);
  EXPECT_EQ(j["stop_reason"].get<std::string>(), "targets_settled");
  EXPECT_EQ(j["method"].get<std::string>(), "windows");
  EXPECT_GT(j["windows_created"].get<int>(), 0);
  EXPECT_LE(j["windows_peak"].get<int>(), j["windows_created"].get<int>());

  // No targets: the whole surface, and the text form says so.
  ASSERT_EQ(run("geodesic '" + grid + "' --source 24 --json"), 0) << stderr_text;
  const json all = json::parse(stdout_text, nullptr, false);
  ASSERT_TRUE(all.is_object()) << stdout_text;
  EXPECT_TRUE(all["targets"].empty());
  EXPECT_EQ(all["stop_reason"].get<std::string>(), "exhausted");
  EXPECT_EQ(all["method"].get<std::string>(), "front");
  ASSERT_EQ(run("geodesic '" + grid + "' --source 24"), 0) << stderr_text;
  EXPECT_NE(stdout_text.find("reached 49 vertices"), std::string::npos) << stdout_text;
  EXPECT_NE(stdout_text.find("front method"), std::string::npos) << stdout_text;

  // The targets from the front method's whole propagation: the same distances and paths.
  ASSERT_EQ(run("geodesic '" + grid + "' --source 0 --targets 48,17 --method front --json"), 0)
      << stderr_text;
  const json front = json::parse(stdout_text, nullptr, false);
  ASSERT_TRUE(front.is_object()) << stdout_text;
  EXPECT_EQ(front["method"].get<std::string>(), "front");
  EXPECT_EQ(front["stop_reason"].get<std::string>(), "exhausted");
  ASSERT_EQ(front["targets"].size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_NEAR(front["targets"][k]["distance"].get<double>(), expected[k], 1e-12 * expected[k]);
    EXPECT_NEAR(front["targets"][k]["path_length"].get<double>(), expected[k], 1e-12 * expected[k]);
  }
  ASSERT_EQ(run("geodesic '" + grid + "' --source 24 --method windows --json"), 0) << stderr_text;
  const json windows = json::parse(stdout_text, nullptr, false);
  ASSERT_TRUE(windows.is_object()) << stdout_text;
  EXPECT_EQ(windows["method"].get<std::string>(), "windows");
}

TEST_F(CliTest, GeodesicBadArgumentsExitTwoWithAMessage) {
  const std::string grid = write_grid_obj(root_ / "grid.obj", 4);
  EXPECT_EQ(run("geodesic '" + grid + "'"), 2);
  EXPECT_NE(stderr_text.find("--source"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("geodesic '" + grid + "' --source x"), 2);
  EXPECT_EQ(run("geodesic '" + grid + "' --source 0 --targets 1,,2"), 2);
  EXPECT_EQ(run("geodesic '" + grid + "' --source 0 --frobnicate"), 2);
  EXPECT_EQ(run("geodesic '" + grid + "' --source 16"), 2);  // 16 vertices: 0..15
  EXPECT_NE(stderr_text.find("geodesic_bad_source"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("geodesic '" + grid + "' --source 0 --targets 3,99"), 2);
  EXPECT_NE(stderr_text.find("geodesic_bad_target"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("geodesic '" + grid + "' --source 0 --targets 3,99 --method front"), 2);
  EXPECT_NE(stderr_text.find("geodesic_bad_target"), std::string::npos) << stderr_text;
  EXPECT_EQ(run("geodesic '" + grid + "' --source 0 --method fastest"), 2);
  EXPECT_NE(stderr_text.find("--method"), std::string::npos) << stderr_text;
  EXPECT_NE(run("geodesic '" + (root_ / "missing.obj").string() + "' --source 0"), 0);
  EXPECT_FALSE(stderr_text.empty());
  EXPECT_TRUE(stdout_text.empty()) << stdout_text;
}

}  // namespace

namespace {

// `pdemesh info --json` (issue 2's stable keys) and `pdemesh convert`, as a user runs them.
TEST_F(CliTest, InfoJsonHasTheStableKeys) {
  ASSERT_EQ(run("info '" + pdemesh::test::sample_model() + "' --json"), 0) << stderr_text;
  const json j = json::parse(stdout_text, nullptr, false);
  ASSERT_TRUE(j.is_object()) << stdout_text;
  for (const char* key : {"raw_vertices", "vertices", "faces", "components", "boundary_loops", "genus",
                          "non_manifold_edges", "non_manifold_vertices", "degenerate_faces_removed",
                          "duplicate_faces_removed", "bbox_min", "bbox_max", "bbox_diagonal"})
    EXPECT_TRUE(j.contains(key)) << key;
  // The sample is a torus: one closed genus-1 component.
  EXPECT_EQ(j["genus"].get<int>(), 1);
  EXPECT_EQ(j["components"].get<int>(), 1);
  EXPECT_EQ(j["boundary_loops"].get<int>(), 0);
  EXPECT_EQ(j["faces"].get<int>(), 4608);
  EXPECT_EQ(j["bbox_min"].size(), 3u);
  double diag2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double d = j["bbox_max"][k].get<double>() - j["bbox_min"][k].get<double>();
    diag2 += d * d;
  }
  EXPECT_NEAR(j["bbox_diagonal"].get<double>(), std::sqrt(diag2), 1e-12);

  EXPECT_EQ(run("info '" + (root_ / "missing.glb").string() + "'"), 2);
  EXPECT_NE(stderr_text.find("pdemesh: error [file_not_found]"), std::string::npos) << stderr_text;
  std::ofstream(root_ / "garbage.glb") << "garbage";
  EXPECT_EQ(run("info '" + (root_ / "garbage.glb").string() + "' --json"), 2);
  EXPECT_NE(stderr_text.find("pdemesh: error [glb_"), std::string::npos) << stderr_text;
  EXPECT_TRUE(stdout_text.empty()) << stdout_text;
}

TEST_F(CliTest, ConvertWritesAReadableGlbEitherWay) {
  for (const char* compression : {"none", "draco"}) {
    const fs::path out = root_ / (std::string("torus_") + compression + ".glb");
    ASSERT_EQ(run("convert '" + pdemesh::test::sample_model() + "' '" + out.string() + "' --compression " +
                  compression),
              0)
        << stderr_text;
    auto mesh = pdemesh::read_mesh_file(out.string());
    ASSERT_TRUE(mesh.ok()) << compression;
    EXPECT_EQ(mesh->mesh.faces.size(), 4608u) << compression;
  }
  EXPECT_EQ(run("convert '" + pdemesh::test::sample_model() + "' '" + (root_ / "x.glb").string() +
                "' --compression zip"),
            2);
  EXPECT_FALSE(fs::exists(root_ / "x.glb"));
  EXPECT_EQ(run("convert '" + pdemesh::test::sample_model() + "'"), 2);
}

}  // namespace
