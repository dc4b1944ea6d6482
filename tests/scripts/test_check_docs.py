"""scripts/check-docs.py on a constructed repository: what it reports and what it lets pass."""
import pathlib
import subprocess
import sys
import tempfile
import unittest

CHECKER = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "check-docs.py"


class CheckDocsTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.root = pathlib.Path(self.dir.name)
        subprocess.run(["git", "init", "-q", str(self.root)], check=True)
        (self.root / ".gitignore").write_text("/runs/\n/deploy/token\n")
        for path in ("scripts/train.sh", "models/sac-seed1.pt", "models/sac-seed1-best.pt", "docs/ENV.md"):
            (self.root / path).parent.mkdir(parents=True, exist_ok=True)
            (self.root / path).write_text("")
        (self.root / "tests").mkdir()
        (self.root / "tests" / "a_test.cc").write_text(
            "TEST(Replay, KeepsRows) {}\nTEST_P(Head, Forward) {}\n"
            "INSTANTIATE_TEST_SUITE_P(Isa, Head, ::testing::Values(1));\n")
        (self.root / "tests" / "CMakeLists.txt").write_text("add_test(NAME Static.Check COMMAND true)\n")
        (self.root / "proto").mkdir()
        (self.root / "proto" / "x.proto").write_text("service Learner {\n  rpc GetStatus(A) returns (B);\n}\n")

    def tearDown(self):
        self.dir.cleanup()

    def check(self, readme):
        (self.root / "README.md").write_text(readme)
        return subprocess.run([sys.executable, str(CHECKER), str(self.root)], capture_output=True, text=True)

    def test_existing_references_pass(self):
        result = self.check(
            "`scripts/train.sh`, `models/sac-seed1{,-best}.pt`, `docs/ENV.md`, `models/*.pt`\n"
            "`Replay.KeepsRows`, `Head.Forward`, `Isa/Head.Forward`, `Static.Check`, `Learner.GetStatus`\n"
            "made by commands: `runs/sac-fast-seed1`, `deploy/token`; many: `models/NAME-seedS.pt`\n"
            "not references: `desac train --seed 2`, `a.b`, `std::string`\n")
        self.assertEqual(result.returncode, 0, result.stdout + result.stderr)
        self.assertEqual(result.stdout, "")

    def test_each_dangling_reference_is_one_line_with_file_and_line(self):
        result = self.check(
            "fine: `scripts/train.sh`\n"
            "`scripts/gone.sh` and `models/sac-seed1{,-last}.pt`\n"
            "`Replay.LosesRows`, `models/*.onnx`\n")
        self.assertEqual(result.returncode, 1)
        self.assertEqual(result.stdout.splitlines(), [
            "README.md:2: no such path scripts/gone.sh",
            "README.md:2: no such path models/sac-seed1-last.pt",
            "README.md:3: no test named Replay.LosesRows",
            "README.md:3: nothing matches models/*.onnx",
            "4 dangling reference(s) in the docs",
        ])

    def test_links_name_existing_files_and_headings(self):
        (self.root / "docs" / "ENV.md").write_text(
            "# The radar: exp(-d^2 / sigma2), scale 9\n## Notes\n## Notes\n```\n# not a heading\n```\n")
        result = self.check(
            "# Top\n"
            "[ok](docs/ENV.md) [ok](docs/ENV.md#the-radar-exp-d2--sigma2-scale-9) [ok](#top)\n"
            "[ok](docs/ENV.md#notes-1) [ok](https://example.com/x#y) [ok](scripts/train.sh)\n"
            "[bad](docs/GONE.md) ![bad](docs/figures/gone.png)\n"
            "[bad](docs/ENV.md#notes-2) [bad](docs/ENV.md#not-a-heading) [bad](#bottom)\n"
            "[bad](../shared/spec/ENV.md)\n")
        self.assertEqual(result.returncode, 1)
        self.assertEqual(result.stdout.splitlines(), [
            "README.md:4: link to a missing file docs/GONE.md",
            "README.md:4: link to a missing file docs/figures/gone.png",
            "README.md:5: no heading #notes-2 in docs/ENV.md",
            "README.md:5: no heading #not-a-heading in docs/ENV.md",
            "README.md:5: no heading #bottom in README.md",
            "README.md:6: link outside the repository ../shared/spec/ENV.md",
            "6 dangling reference(s) in the docs",
        ])


if __name__ == "__main__":
    unittest.main()
