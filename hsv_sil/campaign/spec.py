"""What a campaign flies: cases, grids, sampled parameters and common overrides, checked before flying.

The runs are the product ``cases x variants x grid_1 x ... x grid_n x samples``:
every case, under every variant (a named set of overrides, for studies that
change several parameters together), at every grid point with every sampled point. Samples are uniform or Latin
hypercube draws (``scipy.stats.qmc``) from ``numpy.random.default_rng(seed)``,
so a spec names its runs exactly. A spec comes from the command line or a YAML
file with the same keys (``config/campaigns/*.yaml``)::

    cases: [nominal, random0-99]
    grid: {V_step: [-100, 100], h_step: [-1000, 1000]}
    sample: {k_V: [0.04, 0.16]}
    samples: 50
    seed: 1
    sampling: lhs
    set: {V_wn: 0.06}
    variants: {baseline: {}, slow V prefilter: {V_wn: 0.06, V_zeta: 1.0}}
    duration: 200
    noise_seeds: true   # each run its own sensor_seed and turbulence_seed (seed * 1000000 + run index)
    oracle_distance: true      # also fly each run's oracle twin: the oracle_L2_* metrics

A controller is a parameter like any other (``grid: {controller: [ii, ce, oracle]}``, or
in variants); the report then sets the controllers side by side.
"""
from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_ros import configuration, parameters
from hsv_ros.parameters import ConfigError, read_yaml

SAMPLING = ('lhs', 'uniform')
_RANGE = re.compile(r'^([A-Za-z_]+?)(\d+)-(?:\1)?(\d+)$')
KEYS = ('cases', 'variants', 'grid', 'sample', 'samples', 'seed', 'sampling', 'set', 'params', 'duration',
        'noise_seeds', 'oracle_distance')
#: The seeds :attr:`CampaignSpec.noise_seeds` gives each run its own of.
NOISE_SEEDS = ('sensor_seed', 'turbulence_seed')


def expand_cases(items: list[str], where: str = '--cases') -> list[str]:
    """``['nominal', 'random0-3']`` -> ``['nominal', 'random0', ..., 'random3']``, each name checked.

    :raises ConfigError: an unknown case or a range that runs backwards.
    """
    out: list[str] = []
    for item in items:
        for name in (n.strip() for n in str(item).split(',')):
            if not name:
                raise ConfigError(f'{where}: empty case name in {item!r}')
            m = _RANGE.match(name)
            if m:
                prefix, lo, hi = m.group(1), int(m.group(2)), int(m.group(3))
                if hi < lo:
                    raise ConfigError(f'{where}: range {name!r} runs backwards')
                out.extend(f'{prefix}{i}' for i in range(lo, hi + 1))
            else:
                out.append(name)
    for name in dict.fromkeys(out):
        configuration.validate({'uncertainty_case': name}, where)
    return out


def _spec_of(name: str, where: str) -> parameters.ParamSpec:
    spec = configuration.spec_named(name)
    if spec is None:
        raise ConfigError(f'{where}: unknown parameter {name!r}')
    if name == 'uncertainty_case':
        raise ConfigError(f'{where}: fly uncertainty cases with --cases (cases:), not as a parameter')
    return spec


def _value(name: str, value: Any, where: str) -> Any:
    if isinstance(value, str):
        value = yaml.safe_load(value)
    return configuration.validate({name: value}, where)[name]


@dataclass(frozen=True)
class Run:
    """One run of a campaign: its index, case, variant and the values it varies.

    What it flies with is :meth:`overrides` over the campaign's base values
    (:meth:`CampaignSpec.base_values`): a run carries only what differs, so a
    hundred thousand of them stay small.
    """

    index: int
    case: str
    variant: str | None
    varied: dict[str, Any]  #: the variant's overrides, then the grid and sampled values

    def overrides(self) -> dict[str, Any]:
        return {**self.varied, 'uncertainty_case': self.case}

    def values(self, base: dict[str, Any]) -> dict[str, Any]:
        return {**base, **self.overrides()}


@dataclass
class CampaignSpec:
    """A validated campaign: build with :meth:`from_mapping` (YAML) or the command line."""

    cases: list[str] = field(default_factory=lambda: ['nominal'])
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    sample: dict[str, tuple[float, float]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    sampling: str = 'lhs'
    set: dict[str, Any] = field(default_factory=dict)
    params: str | None = None
    duration: float | None = None
    #: Each run flies its own noise: :data:`NOISE_SEEDS` = ``seed * 1000000 + index`` unless varied or set.
    noise_seeds: bool = False
    oracle_distance: bool = False  #: fly each run's oracle twin and measure the distance to it

    @classmethod
    def from_mapping(cls, data: Any, where: str) -> CampaignSpec:
        """A spec from a YAML mapping with the keys of :data:`KEYS`.

        :raises ConfigError: an unknown key, parameter or value, an empty grid, a bad range.
        """
        if not isinstance(data, dict):
            raise ConfigError(f'{where}: a campaign spec is a mapping of {", ".join(KEYS)}')
        unknown = sorted(set(data) - set(KEYS))
        if unknown:
            raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)} (known: {", ".join(KEYS)})')
        cases = data.get('cases', ['nominal'])
        grid = data.get('grid') or {}
        sample = data.get('sample') or {}
        overrides = data.get('set') or {}
        variants = data.get('variants') or {}
        for key, value in (('grid', grid), ('sample', sample), ('set', overrides), ('variants', variants)):
            if not isinstance(value, dict):
                raise ConfigError(f'{where}: {key} must map names to values')
        for name, body in variants.items():
            if not isinstance(body, dict):
                raise ConfigError(f'{where}: variant {name!r} must map parameter names to values')
        spec = cls(
            cases=expand_cases(cases if isinstance(cases, list) else [cases], f'{where}: cases'),
            variants={str(n): dict(v) for n, v in variants.items()},
            grid={n: v if isinstance(v, list) else [v] for n, v in grid.items()},
            sample={n: _bounds(n, v, f'{where}: sample') for n, v in sample.items()},
            samples=_integer(data.get('samples', 0), f'{where}: samples'),
            seed=_integer(data.get('seed', 0), f'{where}: seed'),
            sampling=data.get('sampling', 'lhs'),
            set=dict(overrides),
            params=data.get('params'),
            duration=data.get('duration'),
            noise_seeds=data.get('noise_seeds', False),
            oracle_distance=data.get('oracle_distance', False))
        spec.check(where)
        return spec

    def check(self, where: str = 'campaign') -> None:
        """Validate every name and value (also each run's combination, in :meth:`runs`).

        :raises ConfigError: with one line saying what and where.
        """
        if not self.cases:
            raise ConfigError(f'{where}: no cases to fly')
        if not isinstance(self.noise_seeds, bool):
            raise ConfigError(f'{where}: noise_seeds must be true or false, got {self.noise_seeds!r}')
        if self.sampling not in SAMPLING:
            raise ConfigError(f'{where}: sampling must be one of {", ".join(SAMPLING)}, got {self.sampling!r}')
        for variant, body in self.variants.items():
            for name in body:
                _spec_of(name, f'{where}: variant {variant!r}')
            self.variants[variant] = configuration.validate(
                {n: _value(n, v, f'{where}: variant {variant!r}') for n, v in body.items()},
                f'{where}: variant {variant!r}')
            clash = sorted(set(body) & (set(self.grid) | set(self.sample)))
            if clash:
                raise ConfigError(f'{where}: variant {variant!r} sets {", ".join(clash)}, which is also varied')
        for name, values in self.grid.items():
            _spec_of(name, f'{where}: grid')
            if not values:
                raise ConfigError(f'{where}: grid {name} has no values')
            self.grid[name] = [_value(name, v, f'{where}: grid {name}') for v in values]
        for name, (lo, hi) in self.sample.items():
            spec = _spec_of(name, f'{where}: sample')
            if type(spec.default) is not float:
                raise ConfigError(f'{where}: sample {name}: only real-valued parameters can be sampled '
                                  f'(grid it instead)')
            _value(name, lo, f'{where}: sample {name} lower bound')
            _value(name, hi, f'{where}: sample {name} upper bound')
            if not lo < hi:
                raise ConfigError(f'{where}: sample {name}: lower bound {lo} must be < upper bound {hi}')
        if self.sample and self.samples < 1:
            raise ConfigError(f'{where}: sampled parameters need samples >= 1')
        if self.samples and not self.sample:
            raise ConfigError(f'{where}: samples = {self.samples} but no parameter to sample')
        both = sorted(set(self.grid) & set(self.sample))
        if both:
            raise ConfigError(f'{where}: {", ".join(both)} both gridded and sampled')
        if self.duration is not None:
            self.duration = _value('duration', self.duration, f'{where}: duration')
        if not isinstance(self.oracle_distance, bool):
            raise ConfigError(f'{where}: oracle_distance must be true or false, got {self.oracle_distance!r}')
        for name in self.set:
            _spec_of(name, f'{where}: set')
        self.set = configuration.validate({n: _value(n, v, f'{where}: set') if isinstance(v, str) else v
                                        for n, v in self.set.items()}, f'{where}: set')

    def base_values(self) -> dict[str, Any]:
        """Values every run shares: the parameter file, the overrides, the duration."""
        values = {**configuration.Config().values(),
                  **configuration.load_file(self.params or configuration.default_params_file())}
        values.update(self.set)
        if self.duration is not None:
            values['duration'] = self.duration
        return values

    def sample_points(self) -> np.ndarray:
        """The sampled values, shape ``(samples, len(sample))``."""
        if not self.sample:
            return np.zeros((1, 0))
        rng = np.random.default_rng(self.seed)
        d = len(self.sample)
        if self.sampling == 'lhs':
            from scipy.stats import qmc
            unit = qmc.LatinHypercube(d=d, seed=rng).random(self.samples)
        else:
            unit = rng.uniform(size=(self.samples, d))
        lo = np.array([b[0] for b in self.sample.values()], dtype=float)
        hi = np.array([b[1] for b in self.sample.values()], dtype=float)
        return lo + unit * (hi - lo)

    def varied_names(self) -> list[str]:
        return [*self.grid, *self.sample]

    def run_count(self) -> int:
        """Number of runs: cases x variants x grid points x sampled points."""
        return len(self.cases) * max(1, len(self.variants)) * math.prod(len(v) for v in self.grid.values()) \
            * (self.samples if self.sample else 1)

    def iter_runs(self) -> Iterator[Run]:
        """Every run of the campaign in index order, made as it is asked for (a hundred thousand
        need not be held at once), each one's values validated together.

        :raises ConfigError: a combination that is not admissible (e.g. ``beta_min >= beta_max``).
        """
        base = self.base_values()
        configuration.validate({'beta_min': base['beta_min'], 'beta_max': base['beta_max']}, 'campaign')
        points = self.sample_points()
        variants = self._variants()
        for index, (case, variant, grid_point, sample_point) in enumerate(itertools.product(
                self.cases, variants, itertools.product(*self.grid.values()), points)):
            yield self._run(index, case, variant, grid_point, sample_point, base)

    def run(self, index: int) -> Run:
        """Run ``index`` alone (as :meth:`iter_runs` makes it), from its place in the product."""
        variants = list(self._variants())
        axes: list[list[Any]] = [self.cases, variants, *self.grid.values()]
        points = self.sample_points()
        rest, sample = divmod(index, len(points))
        picked = []
        for axis in reversed(axes):
            rest, i = divmod(rest, len(axis))
            picked.append(axis[i])
        case, variant, *grid_point = reversed(picked)
        return self._run(index, case, variant, grid_point, points[sample], self.base_values())

    def runs(self) -> list[Run]:
        """Every run of the campaign (:meth:`iter_runs`), as a list."""
        return list(self.iter_runs())

    def _variants(self) -> dict[str | None, dict[str, Any]]:
        named: dict[str | None, dict[str, Any]] = dict(self.variants.items())
        return named if named else {None: {}}

    def _run(self, index: int, case: str, variant: str | None, grid_point: Any, sample_point: Any,
             base: dict[str, Any]) -> Run:
        varied = {**self._variants()[variant], **dict(zip(self.grid, grid_point))}
        varied.update({n: float(v) for n, v in zip(self.sample, sample_point)})
        if self.noise_seeds:
            for name in NOISE_SEEDS:
                if name not in varied and name not in self.set:
                    varied[name] = self.seed * 1_000_000 + index
        run = Run(index, case, variant, varied)
        if {'beta_min', 'beta_max'} & set(varied):
            # Each value is checked already; what is left is the cross-check of the actuator interval.
            values = run.values(base)
            configuration.validate({'beta_min': values['beta_min'], 'beta_max': values['beta_max']},
                                f'run {run.index} ({case}, {_describe(varied)})')
        return run

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['sample'] = {n: list(b) for n, b in self.sample.items()}
        return d


def _describe(varied: dict[str, Any]) -> str:
    return ', '.join(f'{n} = {v}' for n, v in varied.items()) or 'no varied parameter'


def _integer(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f'{where}: must be an integer >= 0, got {value!r}')
    return value


def _bounds(name: str, value: Any, where: str) -> tuple[float, float]:
    """``[lo, hi]`` or ``'lo:hi'`` -> ``(lo, hi)``."""
    if isinstance(value, str):
        low, sep, high = value.partition(':')
        if not sep:
            raise ConfigError(f'{where}: {name}={value!r}: expected LO:HI')
        value = [low, high]
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise ConfigError(f'{where}: {name}: expected [LO, HI] or LO:HI, got {value!r}')
    try:
        lo, hi = (float(yaml.safe_load(v)) if isinstance(v, str) else float(v) for v in value)
    except (TypeError, ValueError, yaml.YAMLError):
        raise ConfigError(f'{where}: {name}: bounds must be numbers, got {value!r}') from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f'{where}: {name}: bounds must be finite, got {value!r}')
    return lo, hi


def load_spec(path: str | Path) -> CampaignSpec:
    """Read a campaign YAML file. :raises ConfigError: unreadable, not YAML, or a bad spec."""
    path = Path(path)
    data = read_yaml(path)
    spec = CampaignSpec.from_mapping(data or {}, str(path))
    if spec.params is not None and not Path(spec.params).is_absolute():
        relative = path.parent / spec.params
        if relative.is_file():
            spec.params = str(relative)
    return spec
