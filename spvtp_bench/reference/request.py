"""What one ``spot reference`` or ``lerobot reference`` command asks for: checked, then done.

:class:`SpotRequest` and :class:`LeRobotRequest` hold a command's options as typed (the ``--run``, ``--seeds``,
``--set`` and ``--verify`` texts, the modes) and check them on construction, each refusal one line, in this order:
the plan's options, then the combinations of modes; ``options`` is then the plan they give (for ``--verify``, the
committed folder's). :meth:`SpotRequest.run` and :meth:`LeRobotRequest.run` do what was asked: print the commands
(``--dry-run``), run the plan and collect it, collect only, retrain and compare one committed run (``--verify``),
rewrite the README's blocks. The CLI parses the options into a request and runs it; a notebook can do the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ConfigError
from ..paths import README, REFERENCE_ROOT
from . import lerobot, readme, spot
from .verify import passed, verify_text


@dataclass(frozen=True)
class SpotRequest:
    """One ``spvtp-bench spot reference``: SPOT's plan and what to do with it.

    Attributes:
        configuration: SPOT's configuration (the CLI gives the baselines' presets).
        scale, preset, settings, threads, feature_threads, resamples, allow_few_episodes, width, height: the
            plan's options (:class:`spot.Options`).
        runs: the ``--run`` texts, ``VARIANT:SEED[,SEED...]`` (none: the preset's default runs).
        work: the scratch folder (needed to run, collect or verify).
        jobs: the trainings run at the same time.
        reference_root: where ``synthetic-<scale>/`` is (None: the repository's ``reference_results/``).
        readme: a README whose generated blocks are rewritten too; ``readme_only``: only that (the repository's
            README when ``readme`` is None).
        collect_only: write the reference folder from ``work``'s outputs, run nothing; ``partial``: the finished
            runs of an unfinished plan.
        retrain: train every planned run, reusing none of the committed ones.
        dry_run: print the commands, run nothing.
        verify: ``VARIANT:SEED``, one committed run to retrain in an empty ``work`` and compare; with no other
            mode and no ``runs`` (the plan is the committed folder's).
        options: the plan, checked (derived); ``verify_run``: ``verify`` as (variant, seed).
    """

    configuration: spot.SpotConfiguration
    scale: str = "small"
    runs: tuple[str, ...] = ()
    preset: str = "cpu"
    settings: tuple[str, ...] = ()
    threads: int = 1
    feature_threads: int = 2
    resamples: int = 10_000
    allow_few_episodes: bool = False
    width: int | None = None
    height: int | None = None
    work: str | None = None
    jobs: int = 1
    reference_root: str | Path | None = None
    readme: str | None = None
    readme_only: bool = False
    collect_only: bool = False
    partial: bool = False
    retrain: bool = False
    dry_run: bool = False
    verify: str | None = None
    options: spot.Options = field(init=False)
    verify_run: tuple[str, int] | None = field(init=False)

    def __post_init__(self) -> None:
        o, run = self._verify_plan(self.verify) if self.verify is not None else (self._plan(), None)
        object.__setattr__(self, "options", o)
        object.__setattr__(self, "verify_run", run)

    @property
    def root(self) -> str | Path:
        return self.reference_root or REFERENCE_ROOT

    def _options(self, runs: spot.Runs, settings: tuple[str, ...]) -> spot.Options:
        """The plan's options with ``runs`` and ``settings``, checked, the backbone caching its configuration's."""
        o = spot.Options(scale=self.scale, runs=runs, preset=self.preset, settings=settings, threads=self.threads,
                         feature_threads=self.feature_threads, resamples=self.resamples,
                         allow_few_episodes=self.allow_few_episodes, width=self.width, height=self.height)
        spot.check_options(o)
        return self.configuration.with_backbone_caching(o)

    def _plan(self) -> spot.Options:
        o = self._options(tuple(spot.parse_run(r) for r in self.runs) or spot.default_runs(self.preset),
                          tuple(self.settings))
        if self.jobs < 1:
            raise ConfigError("--jobs must be >= 1", fix="pass --jobs 2")
        if self.partial and not self.collect_only:
            raise ConfigError("--partial goes with --collect-only", fix="pass --collect-only --partial")
        if self.retrain and (self.collect_only or self.dry_run or self.readme_only):
            raise ConfigError("--retrain runs trainings: it goes with none of --collect-only, --dry-run, --readme-only",
                              fix="drop one of them")
        if self.readme_only and (self.collect_only or self.dry_run):
            raise ConfigError("--readme-only runs nothing: it goes with neither --collect-only nor --dry-run",
                              fix="pass one of them")
        if self.work is None and not (self.dry_run or self.readme_only):
            raise ConfigError("--work is required to run or collect", fix="pass --work /tmp/spot-ref")
        return o

    def _verify_plan(self, text: str) -> tuple[spot.Options, tuple[str, int]]:
        """The committed folder's plan and settings, as its commands.md ran them (unless ``settings`` say
        otherwise), and the run ``text`` names."""
        if any((self.readme, self.readme_only, self.collect_only, self.partial, self.retrain, self.dry_run)) \
                or self.runs:
            raise ConfigError("--verify retrains one run and writes nothing else: it goes with none of --run, "
                              "--readme, --readme-only, --collect-only, --partial, --retrain, --dry-run",
                              fix="drop them")
        if self.work is None:
            raise ConfigError("--verify needs a scratch folder", fix="pass --work /tmp/spot-verify (an empty folder)")
        variant, seeds = spot.parse_run(text)
        if len(seeds) != 1:
            raise ConfigError(f"--verify {text!r} names {len(seeds)} seeds; it retrains one run",
                              fix=f"pass --verify {variant}:{seeds[0]}")
        runs, settings = spot.committed_plan(spot.Options(scale=self.scale, preset=self.preset), self.root)
        return self._options(runs, tuple(self.settings) or settings), (variant, seeds[0])

    def run(self, echo: Callable[[str], None] = print) -> bool:
        """Do what was asked; False only when the ``verify`` run lands outside the committed seeds' spread."""
        o, root = self.options, self.root
        if self.verify_run is not None:
            assert self.work is not None
            variant, seed = self.verify_run
            report = spot.verify_run(o, variant, seed, self.work, self.configuration.config_shas(o), root, echo=echo)
            echo(verify_text(report))
            return passed(report)
        if self.dry_run:
            echo(spot.commands_text(o))
            return True
        if not self.readme_only:
            assert self.work is not None
            if self.collect_only:
                dest = (spot.collect_partial if self.partial else spot.collect)(o, self.work, root)
            else:
                shas = None if self.retrain else self.configuration.config_shas(o)
                dest = spot.regenerate(o, self.work, self.jobs, root, echo=echo, reuse=shas)
            echo(f"wrote {dest}")
        if self.readme or self.readme_only:
            names = readme.update_readme(self.readme or README, reference_root=root)
            echo(f"rewrote README blocks: {', '.join(names) or 'none'}")
        return True


@dataclass(frozen=True)
class LeRobotRequest:
    """One ``spvtp-bench lerobot reference``: LeRobot's round trip and what to do with it.

    Attributes:
        scale, steps, batch_size, threads, num_workers, image_size, resamples, allow_few_episodes, width, height:
            the plan's options (:class:`lerobot.Options`).
        seeds: the ``--seeds`` text, ``42,0,1``.
        settings: the ``--set key=value`` texts, each replacing its key's value in ``lerobot.ACT_SETTINGS``.
        work: the scratch folder (needed to run, collect or verify).
        reference_root: where ``synthetic-<scale>/`` is (None: the repository's ``reference_results/``).
        readme: a README whose generated blocks are rewritten too.
        collect_only: write the reference folder from ``work``'s outputs, run nothing.
        dry_run: print the commands, run nothing (whatever else is asked).
        verify: the seed of the committed ACT run to retrain in an empty ``work`` and compare, as committed
            (with none of ``collect_only``, ``readme``, ``settings``).
        options: the plan, checked (derived; for ``verify``, the committed run's).
    """

    scale: str = "small"
    seeds: str = "42,0,1"
    settings: tuple[str, ...] = ()
    steps: int = 300
    batch_size: int = 16
    threads: int = 1
    num_workers: int = 1
    image_size: int = lerobot.IMAGE_SIZE
    resamples: int = 10_000
    allow_few_episodes: bool = False
    width: int | None = None
    height: int | None = None
    work: str | None = None
    reference_root: str | Path | None = None
    readme: str | None = None
    collect_only: bool = False
    dry_run: bool = False
    verify: int | None = None
    options: lerobot.Options = field(init=False)

    def __post_init__(self) -> None:
        settings = lerobot.merged_settings(self.settings)
        o = lerobot.Options(scale=self.scale, seeds=lerobot.parse_seeds(self.seeds), steps=self.steps,
                            batch_size=self.batch_size, threads=self.threads, num_workers=self.num_workers,
                            image_size=self.image_size, resamples=self.resamples,
                            allow_few_episodes=self.allow_few_episodes, settings=settings, width=self.width,
                            height=self.height)
        lerobot.check_options(o)
        if not self.dry_run:
            if self.work is None:
                raise ConfigError("--work is required to run or collect", fix="pass --work /tmp/lerobot-ref")
            if self.verify is not None:
                if self.collect_only or self.readme or self.settings:
                    raise ConfigError("--verify retrains the committed run as committed: it goes with none of "
                                      "--collect-only, --readme, --set", fix="drop them")
                o = lerobot.committed_options(o, self.verify, self.root)
        object.__setattr__(self, "options", o)

    @property
    def root(self) -> str | Path:
        return self.reference_root or REFERENCE_ROOT

    def run(self, echo: Callable[[str], None] = print) -> bool:
        """Do what was asked; False only when the ``verify`` run lands outside the committed seeds' spread."""
        o, root = self.options, self.root
        if self.dry_run:
            echo(lerobot.commands_text(o, root))
            return True
        from ..interop.lerobot import require_lerobot

        assert self.work is not None
        if self.verify is not None:
            require_lerobot()
            report = lerobot.verify_run(o, self.verify, self.work, root, echo=echo)
            echo(verify_text(report))
            return passed(report)
        if not self.collect_only:
            require_lerobot()
        dest = lerobot.collect(o, self.work, root) if self.collect_only else lerobot.regenerate(o, self.work, root,
                                                                                              echo=echo)
        echo(f"wrote {dest}")
        if self.readme:
            names = readme.update_readme(self.readme, reference_root=root)
            echo(f"rewrote README blocks: {', '.join(names) or 'none'}")
        return True
