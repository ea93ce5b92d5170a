"""The bad-input corpus: malformed and hostile recipes get one clean ``file:line: key: message``.

Each case is a recipe that once ended in a traceback, ran without bound, or was accepted and
failed (or ran to a nonsense "done") later. Here every one must be refused by the validation
pass that ``--dry-run`` and a real run share (:func:`minco_cli.runner.api.plan`), naming the
file and the line or key. Nothing is trained.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_app import app
from typer.testing import CliRunner

from minco_cli.runner import expand as expand_module
from minco_cli.runner.api import plan
from minco_cli.runner.paths import REPO_ROOT
from minco_cli.runner.recipe import MAX_RECIPE_BYTES, RecipeError

GOOD = "methods: [minco]\ntasks: [toy:reach]\n"
SHORT_BUDGET = "budget: {total_env_steps: 4000, eval_every_env_steps: 2000}\n"
CLIPS = REPO_ROOT.parent / "shared" / "data" / "videos" / "train"


def _alias_levels(levels: int, width: int, indent: str = "", leaf: str = "x") -> str:
    """YAML anchors each listing ``width`` aliases of the previous one: width**levels leaves."""
    lines = [f"{indent}l0: &l0 [{leaf}]"]
    for level in range(1, levels + 1):
        lines.append(f"{indent}l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


# case -> (recipe text or bytes, fragments the message must contain)
CORPUS: dict[str, tuple[str | bytes, list[str]]] = {
    # tracebacks before
    "non-UTF-8 bytes": (b"methods: [minco]\ntasks: [toy:reach\xff]\n", [":2:", "not UTF-8", "0xff"]),
    "NaN setting": (GOOD + "overrides:\n  kl.a: .nan\n", [":4:", "overrides.kl.a", "finite"]),
    "infinite setting": (GOOD + "axes:\n  kl.c: [0.1, .inf]\n", [":4:", "axes.kl.c[1]", "finite"]),
    "overflowing float": (GOOD + "overrides:\n  kl.b: 1e999\n", [":4:", "overrides.kl.b", "finite"]),
    "deeply nested list": (GOOD + "description: " + "[" * 3000 + "]" * 3000 + "\n", [":3:", "nested deeper than"]),
    "action repeat 0": (GOOD + "overrides:\n  env.action_repeat: 0\n", [":4:", "overrides.env.action_repeat", ">= 1"]),
    "seed of 10^29": (GOOD + f"seeds: [{10**29}]\n", [":3:", "seeds[0]", "2147483647"]),
    "an unlisted dm-control task by its short name": ("methods: [minco]\ntasks: [cartpole-balance]\n",
                                                      [":2:", "tasks[0]", "not a listed task, so give its suite: "
                                                       "dmc:cartpole-balance or dmc_distracted:cartpole-balance"]),
    "rich markup in a task id": ("methods: [minco]\ntasks: ['toy:[/red]']\n", [":2:", "tasks[0]", "[/red]"]),
    # unbounded time or memory before
    "alias bomb": (GOOD + "overrides:\n  env.options:\n" + _alias_levels(9, 9, "    "),
                   [":1:", "more than 20000 values"]),
    "alias bomb of long strings": (GOOD + "overrides:\n  env.options:\n" + _alias_levels(3, 20, "    ", "x" * 1000),
                                   [":1:", "more than 1000000 characters"]),
    "endless alias": ("methods: &m [minco, *m]\ntasks: [toy:reach]\n", [":1:", "endless"]),
    "a billion seeds": (GOOD + "seeds: 1000000000\n", [":3:", "seeds", "max_jobs = 10000"]),
    "a 40^4 grid": (GOOD + "axes:\n" + "".join(f"  kl.{key}: [{', '.join(str(v + 1) for v in range(40))}]\n"
                                               for key in ("a", "b", "c", "weight")),
                    [":3:", "axes", "2560000 jobs", "resources.max_jobs"]),
    "aliases inflating env.options": (GOOD + "overrides:\n  env.options:\n" + _alias_levels(4, 9, "    ", "x" * 20),
                                      [":4:", "overrides.env.options", "larger than 65536 bytes"]),
    "recipe larger than the limit": (GOOD + "description: " + "x" * MAX_RECIPE_BYTES + "\n", ["larger than"]),
    # accepted though invalid before
    "negative seed": (GOOD + "seeds: [-1]\n", [":3:", "seeds[0]", "greater than or equal to 0"]),
    "negative seed count": (GOOD + "seeds: -3\n", [":3:", "seeds", "seed count"]),
    "reversed seed range": (GOOD + "seeds: 4-1\n", [":3:", "seeds", "the range ends before it starts"]),
    "seed range past max_jobs": (GOOD + "resources: {max_jobs: 3}\nseeds: 0-9\n", [":4:", "seeds", "more than 3 seeds"]),
    "negative budget": (GOOD + "budget: {total_env_steps: -5}\n", [":3:", "budget.total_env_steps", "greater than 0"]),
    "negative batch size": (GOOD + SHORT_BUDGET + "overrides: {schedule.batch_size: -4}\n",
                            [":4:", "overrides.schedule.batch_size", "greater than 0"]),
    "zero budget": (GOOD + "budget: {total_env_steps: 0}\n", [":3:", "budget.total_env_steps", "greater than 0"]),
    "zero eval episodes": (GOOD + "budget: {eval_episodes: 0}\n", [":3:", "budget.eval_episodes", "greater than 0"]),
    "evaluation past the budget": (GOOD + "budget:\n  total_env_steps: 4000\n  eval_every_env_steps: 10000\n",
                                   [":5:", "budget.eval_every_env_steps", "past the budget"]),
    "missing videos": (GOOD + "videos: {train: no/such/clips}\n",
                       [":3:", "videos.train", "no videos at", "no such file or directory (relative paths are taken from",
                        "*Reproducing the paper* says where", "--set env.videos=DIR --set env.eval_videos=DIR"]),
    "videos that do not decode": (GOOD + "videos: {train: broken, relative_to: recipe}\n",
                                  [":3:", "videos.train", "cannot decode"]),
    "a glob over the whole file system": (GOOD + "videos: {train: '/**/*'}\n", [":3:", "whole file system"]),
    "env.options typo": ("methods: [minco]\ntasks: [dmc:cartpole-swingup]\noverrides:\n  env.options: {fast_rendr: true}\n",
                         [":4:", "overrides.env.options", "fast_rendr", "Did you mean fast_render"]),
    "env option of the wrong type": ("methods: [minco]\ntasks: [dmc:cartpole-swingup]\n"
                                     "overrides:\n  env.options.camera_id: zero\n",
                                     [":4:", "overrides.env.options.camera_id", "must be a int"]),
    "duplicate top-level key": (GOOD + "seeds: [0]\nseeds: [1]\n", [":4:", "seeds", "set twice"]),
    "duplicate nested key": (GOOD + "overrides:\n  kl.a: 1.0\n  kl.a: 2.0\n", [":5:", "overrides.kl.a", "set twice"]),
    "too many workers": (GOOD + "resources: {workers: 100000}\n", [":3:", "resources.workers", "256"]),
    "terminal escape in a name": (GOOD + 'name: "run\\e[2J"\n', [":3:", "name", "control character"]),
    "terminal escape in a method label": ('methods: [{preset: minco, name: "a\\x9b31m"}]\ntasks: [toy:reach]\n',
                                          [":1:", "methods[0].name", "control character"]),
    "raw control byte": (GOOD + "description: a\x1bb\n", [":3:", "invalid YAML"]),
}


@pytest.fixture
def recipe_file(tmp_path: Path):
    """``recipe_file(content)`` writes text or bytes to ``tmp_path/r.yaml`` beside a broken video."""
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "clip.mp4").write_bytes(b"this is not a video")

    def write(content: str | bytes) -> Path:
        path = tmp_path / "r.yaml"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        return path

    return write


@pytest.mark.parametrize("case", list(CORPUS))
def test_every_bad_recipe_is_refused_naming_file_line_and_key(case: str, recipe_file) -> None:
    content, fragments = CORPUS[case]
    path = recipe_file(content)
    with pytest.raises(RecipeError) as caught:
        plan(path)
    message = str(caught.value)
    assert all(line.startswith(f"{path}:") for line in message.splitlines()), message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"


def test_every_problem_of_a_file_is_reported_at_once(recipe_file) -> None:
    path = recipe_file(GOOD + "seeds: [-1]\nresources: {workers: 0}\noverrides:\n  kl.a: .nan\n")
    message = str(pytest.raises(RecipeError, plan, path).value)
    assert [line.split(": ")[1] for line in message.splitlines()] == ["seeds[0]", "resources.workers", "overrides.kl.a"]
    path = recipe_file(GOOD + "overrides:\n  kl.a: .nan\n  kl.c: .inf\nname: \"\\e\"\n")
    assert len(str(pytest.raises(RecipeError, plan, path).value).splitlines()) == 3


def test_a_problem_shared_by_every_job_is_reported_once(recipe_file) -> None:
    path = recipe_file("methods: [minco, dreamer]\ntasks: [toy:reach]\nseeds: 50\nbudget: {batch_size: -1}\n")
    message = str(pytest.raises(RecipeError, plan, path).value)
    assert len(message.splitlines()) == 1 and "budget.batch_size" in message and "method minco" in message


def test_shared_anchors_and_merge_keys_still_work(recipe_file) -> None:
    path = recipe_file("tasks: [toy:reach]\n" + SHORT_BUDGET + "task_overrides:\n  toy:reach: &fast {kl.a: 1.0e-4}\n"
                       "methods:\n  - {preset: minco, name: m1, overrides: *fast}\n"
                       "  - {preset: minco, name: m2, overrides: {<<: *fast, kl.c: 0.5}}\n")
    _, grid = plan(path)
    assert [(job.method, job.config["kl"]["a"]) for job in grid.jobs] == [("m1", 1e-4), ("m2", 1e-4)]
    assert grid.jobs[1].config["kl"]["c"] == 0.5 != grid.jobs[0].config["kl"]["c"]


def test_real_videos_pass_the_checks(recipe_file) -> None:
    if not CLIPS.is_dir():
        pytest.skip(f"no shared clips at {CLIPS}")
    _, grid = plan(recipe_file(GOOD + SHORT_BUDGET + f"videos: {{train: {CLIPS}}}\n"))
    assert grid.jobs[0].config["env"]["videos"] == str(CLIPS)


@pytest.mark.parametrize("dry_run", [True, False])
def test_the_command_exits_2_printing_user_text_literally(dry_run: bool, recipe_file, tmp_path: Path) -> None:
    path = recipe_file("methods: [minco]\ntasks: ['toy:[/red][bold]x']\n")
    arguments = ["run", str(path), "--results", str(tmp_path / "results"), *(["--dry-run"] if dry_run else [])]
    outcome = CliRunner().invoke(app, arguments)
    assert outcome.exit_code == 2, outcome.output
    assert "'toy:[/red][bold]x'" in outcome.output and "Traceback" not in outcome.output
    assert not (tmp_path / "results").exists()


def test_dry_run_checks_the_videos_like_a_real_run(recipe_file, tmp_path: Path) -> None:
    path = recipe_file(GOOD + "videos: {train: no/such/clips}\n")
    outcome = CliRunner().invoke(app, ["run", str(path), "--dry-run", "--results", str(tmp_path / "results")])
    assert outcome.exit_code == 2 and "no videos at" in outcome.output


def test_the_grid_configs_are_bounded_in_total(recipe_file, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(expand_module, "MAX_GRID_CONFIG_BYTES", 50_000)  # about 35 ordinary configs
    path = recipe_file(GOOD + "seeds: 1000\noverrides: {env.options: {video_seed: 7}}\n")
    message = str(pytest.raises(RecipeError, plan, path).value)
    assert len(message.splitlines()) == 1
    assert ":4: overrides.env.options: the grid's resolved configs add up to more than 50000 bytes" in message
