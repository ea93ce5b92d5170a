"""``dmc:<domain>-<task>``: the DeepMind Control Suite from pixels (standard DMC).

The paper's six tasks are listed (cartpole-swingup, hopper-stand, walker-stand, walker-walk,
walker-run, cheetah-run); any other dm-control suite task is accepted by name
(``dmc:ball_in_cup-catch``, ``dmc:point_mass-easy``...).

Observations are camera 0 rendered at ``image_size`` (64x64 in the paper), headless through EGL.
Actions in [-1, 1] are mapped linearly onto the task's action bounds (they already are [-1, 1]
for the six paper tasks). The physics' initial state is drawn from the task's RandomState, seeded
by ``seed`` at construction and by ``reset(seed)``. dm-control's own time limit is lifted: the
episode length is ``EnvSettings.time_limit`` applied by :class:`~minco_cli.envs.base.ActionRepeat`
(1000 environment steps, as in the paper), and ``terminated`` is only true when a task ends an
episode by itself (discount 0), which none of the six does.

Options (``EnvSettings.options``):

- ``appearance``: ``dm_control`` (default, stock assets) or ``repo``: the look of the authors'
  local copy of the suite, which their *standard* DMC runs used as well: blue floor checker
  (``.1 .1 .4``/``.2 .2 .8``) for cartpole and all domains but cheetah, walker and hopper, which
  get a grey checker (``.1 .1 .1``/``.2 .2 .2``); skybox marks black instead of white. Files:
  ``assets/repo_*.xml`` (written for this project from those values).
- ``hopper_dense_reward`` (default: true with ``appearance: repo``, else false): the authors' local
  hopper replaces dm-control's sparse standing term ``tolerance(height, (0.6, 2))`` with
  ``tolerance(height, bounds=(0.6, inf), margin=0.3)`` (gaussian), which is denser; the paper's
  hopper-stand numbers rest on it. The hop and small-control terms are dm-control's.
- ``fast_render`` (default false): see :mod:`minco_cli.envs.mujoco_render`; the default is the
  faithful reused-camera path, pixel-identical to ``physics.render``.
- ``dm_control_render`` (default false): dm-control's own ``physics.render`` path (a new camera
  and scene per frame); slower, same pixels as the default; for comparisons (``minco bench envs``).
- ``camera_id`` (default 0).
- ``state_frames`` (default false; a diagnostic, not the paper): the frame carries the task's state
  observation (:mod:`minco_cli.envs.state_frames`) instead of the camera image, nothing is
  rendered, and the run needs ``network.encoder: state_code`` to read it.

Confirmed against the authors' code: camera 0 at 64x64, action repeat 2, 1000-step episodes,
linear action normalisation. Found different from a clean dm-control setup: their physics was
never seeded (``suite.load`` without ``task_kwargs``), so their initial states are not
reproducible; here they are.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

from .mujoco_render import MujocoRenderer, RenderPath  # sets MUJOCO_GL before dm_control is imported

import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_control.suite import common  # noqa: E402
from dm_control.utils import rewards  # noqa: E402

from .base import EnvSettings, Mode  # noqa: E402
from .options import EnvOptionError, OptionSpec, resolve_options  # noqa: E402
from .state_frames import encode_state  # noqa: E402

TASKS = (
    "cartpole-swingup",
    "hopper-stand",
    "walker-stand",
    "walker-walk",
    "walker-run",
    "cheetah-run",
)

APPEARANCES = ("dm_control", "repo")
# Domains whose floor the authors kept grey (only their skybox is replaced by the video).
GREY_FLOOR_DOMAINS = frozenset({"cheetah", "walker", "hopper"})

OPTION_SPECS: dict[str, OptionSpec] = {
    "appearance": OptionSpec(str, "dm_control", APPEARANCES, "stock or the authors' recoloured assets"),
    "hopper_dense_reward": OptionSpec(bool, None, None, "the authors' denser hopper standing term"),
    "fast_render": OptionSpec(bool, False, None, "no MSAA, small shadow map and buffer"),
    "dm_control_render": OptionSpec(bool, False, None, "dm-control's physics.render, new camera per frame"),
    "camera_id": OptionSpec(int, 0, None, "MuJoCo camera rendered"),
    "state_frames": OptionSpec(bool, False, None, "diagnostic: frames carry the state vector (network.encoder=state_code)"),
}

# dm-control hopper constants (dm_control/suite/hopper.py).
_HOPPER_STAND_HEIGHT = 0.6
_HOPPER_HOP_SPEED = 2.0


def split_task(task: str) -> tuple[str, str]:
    """``walker-walk`` -> (``walker``, ``walk``); domains may hold underscores, not dashes."""
    domain, _, name = task.partition("-")
    return domain, name


def accepts(task: str) -> bool:
    """Any dm-control suite task, written ``domain-task``."""
    return split_task(task) in set(suite.ALL_TASKS)


class DMCEnv:
    """One control step of a dm-control task, rendered on request (no action repeat)."""

    def __init__(
        self,
        task: str,
        image_size: int,
        seed: int,
        *,
        appearance: str = "dm_control",
        hopper_dense_reward: bool = False,
        render_path: RenderPath = "faithful",
        camera_id: int = 0,
        state_frames: bool = False,
    ) -> None:
        domain, name = split_task(task)
        self.domain = domain
        self._env = suite.load(
            domain, name, task_kwargs={"random": seed, "time_limit": float("inf")}
        )
        if appearance == "repo":
            _load_repo_appearance(self._env, domain)
        self._dense_hopper = hopper_dense_reward and domain == "hopper"
        self._hopping = name == "hop"
        spec = self._env.action_spec()
        self._action_low = spec.minimum.astype(np.float64)
        self._action_high = spec.maximum.astype(np.float64)
        self.action_dim = int(spec.shape[0])
        self.observation_shape = (3, image_size, image_size)
        self.renderer: MujocoRenderer | None = None if state_frames else MujocoRenderer(self.physics, image_size, camera_id, render_path)

    @property
    def physics(self) -> Any:
        """The dm-control physics (for rendering paths and tests)."""
        return self._env.physics

    def state_observation(self) -> dict[str, np.ndarray]:
        """The task's own state observation (dm-control's ``get_observation``: cartpole's cart position,
        the pole's cosine and sine, and their velocities), for probes that compare a latent with it."""
        return {name: np.atleast_1d(value).astype(np.float64).ravel() for name, value in self._env.task.get_observation(self.physics).items()}

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            # The task draws the initial state from its own RandomState.
            self._env.task._random = np.random.RandomState(seed)
        self._env.reset()
        return self.render(), {}

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        scaled = self._action_low + (np.asarray(action, dtype=np.float64) + 1.0) * 0.5 * (
            self._action_high - self._action_low
        )
        time_step = self._env.step(scaled)
        reward = self._dense_hopper_reward() if self._dense_hopper else float(time_step.reward or 0.0)
        terminated = bool(time_step.last() and time_step.discount == 0.0)
        return reward, terminated, {"discount": float(time_step.discount)}

    def render(self) -> np.ndarray:
        return self.render_rgb().transpose(2, 0, 1).copy()

    def render_rgb(self) -> np.ndarray:
        """The frame as uint8 (H, W, 3): the camera's, or with ``state_frames`` the state's code."""
        if self.renderer is None:
            state = np.concatenate(list(self.state_observation().values()))
            return encode_state(state, self.observation_shape[-1]).transpose(1, 2, 0)
        return self.renderer.render()

    def close(self) -> None:
        self._env.close()

    def _dense_hopper_reward(self) -> float:
        physics = self.physics
        standing = rewards.tolerance(
            physics.height(), bounds=(_HOPPER_STAND_HEIGHT, float("inf")), margin=_HOPPER_STAND_HEIGHT / 2
        )
        if self._hopping:
            hopping = rewards.tolerance(
                physics.speed(),
                bounds=(_HOPPER_HOP_SPEED, float("inf")),
                margin=_HOPPER_HOP_SPEED / 2,
                value_at_margin=0.5,
                sigmoid="linear",
            )
            return float(standing * hopping)
        small_control = rewards.tolerance(
            physics.control(), margin=1, value_at_margin=0, sigmoid="quadratic"
        ).mean()
        return float(standing * (small_control + 4) / 5)


def _read_asset(name: str) -> bytes:
    return resources.files("minco_cli.envs").joinpath("assets", name).read_bytes()


def repo_assets(domain: str) -> dict[str, bytes]:
    """dm-control's shared XML assets with the authors' recoloured floor and skybox."""
    floor = "grey" if domain in GREY_FLOOR_DOMAINS else "blue"
    assets = dict(common.ASSETS)
    assets["./common/materials.xml"] = _read_asset(f"repo_materials_{floor}_floor.xml")
    assets["./common/skybox.xml"] = _read_asset("repo_skybox.xml")
    return assets


def _load_repo_appearance(env: control.Environment, domain: str) -> None:
    # Same model XML, different included materials: reload the physics in place so the task and
    # environment objects built by suite.load stay valid.
    domain_module = suite._DOMAINS[domain]
    xml, _ = domain_module.get_model_and_assets()
    env.physics.reload_from_xml_string(xml, repo_assets(domain))


def render_path_option(suite_name: str, options: dict[str, Any]) -> RenderPath:
    """The render path that the resolved ``fast_render``/``dm_control_render`` options select."""
    if options["fast_render"] and options["dm_control_render"]:
        raise EnvOptionError(
            f"env options 'fast_render' and 'dm_control_render' of suite {suite_name!r} exclude each other."
        )
    if options["fast_render"]:
        return "fast"
    return "dm_control" if options["dm_control_render"] else "faithful"


def make(task: str, settings: EnvSettings, seed: int, mode: Mode) -> DMCEnv:
    """Build a standard DMC task; train and eval environments are alike (``mode`` unused)."""
    del mode
    options = resolve_options("dmc", settings.options, OPTION_SPECS)
    if options["hopper_dense_reward"] is None:
        options["hopper_dense_reward"] = options["appearance"] == "repo"
    return DMCEnv(
        task,
        settings.image_size,
        seed,
        appearance=options["appearance"],
        hopper_dense_reward=options["hopper_dense_reward"],
        render_path=render_path_option("dmc", options),
        camera_id=options["camera_id"],
        state_frames=options["state_frames"],
    )
