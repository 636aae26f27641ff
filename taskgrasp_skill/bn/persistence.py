"""Saving and loading a fitted TaskNetwork: `NetworkFiles`, the mixin that gives it `save` and `load`.

Files written by `save(directory)`:
  network.bif        the discrete network (BIF; pgmpy and other tools read it; states 0..k-1),
  cpts.npz           the same CPTs in float64, keyed by variable, axes in pyAgrum's order
                     (pyAgrum 3.3.1's BIF reader parses numbers in single precision, ~1e-8 off),
  discretizers.npz   every discretiser's fitted arrays, keyed '<variable>.<attribute>',
  counts.npz         the Dirichlet counts behind the CPTs, same keys and axes (`TaskNetwork.partial_fit`
                     adds to them); absent in networks saved before counts were kept, which load
                     without them,
  network.json       the variable spec, constructor parameters, each discretiser's class name,
                     parameters and fitted scalars, and the SHA-256 of the files above.
Each file is written to a temporary name and moved into place; network.json goes last, so a
reader never pairs files from two different saves without noticing.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable

import numpy as np
import pyagrum as gum
from sklearn.base import clone

from taskgrasp_skill.bn.variable import Variable
from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.exceptions import CorruptFileError

__all__ = ["NetworkFiles"]

_FORMAT = "taskgrasp-skill/TaskNetwork"
_VERSION = 1
_FILES = ("network.bif", "cpts.npz", "discretizers.npz", "network.json")
_DATA_FILES = _FILES[:-1]  # checksummed in network.json
_COUNTS = "counts.npz"  # optional: checksummed in network.json when written


def _sha256(path: str) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic(path: str, write: Callable[[str], None]) -> None:
    """Write through `write(tmp_path)`, then move into place (no half-written file at `path`)."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _read_counts(directory: str) -> dict[str, np.ndarray]:
    """The Dirichlet counts saved beside the CPTs (their checksum already verified)."""
    with np.load(os.path.join(directory, _COUNTS), allow_pickle=False) as npz:
        return {k: npz[k].astype(np.float64) for k in npz.files}


class NetworkFiles:
    """`save` and `load` of a TaskNetwork, mixed into it: they read and set its fitted attributes (`bn_`,
    `variables_`, `discretizers_`, `cardinalities_`, `classes_`, `counts_`) and call its `_check_fitted`, `_spec` and
    `_reset_caches`; `load` builds the network with `cls(variables, target, **params)`."""

    def save(self, directory: str | os.PathLike) -> None:
        """Write network.bif, discretizers.npz and network.json into `directory` (see module doc)."""
        self._check_fitted()
        directory = os.fspath(directory)
        os.makedirs(directory, exist_ok=True)
        paths = {f: os.path.join(directory, f) for f in _FILES}
        arrays, meta_vars = {}, []
        for name, var in self.variables_.items():
            entry: dict = {"name": name, "kind": var.kind, "n_states": self.cardinalities_[name]}
            if var.kind == "discrete":
                entry["states"] = list(var.states)
            else:
                state = self.discretizers_[name].get_state()
                entry["dim"] = var.dim
                entry["discretizer"] = {k: state[k] for k in ("class", "params", "attributes")}
                for key, arr in state["arrays"].items():
                    arrays[f"{name}.{key}"] = arr
            meta_vars.append(entry)

        def npz_writer(content: dict[str, np.ndarray]) -> Callable[[str], None]:
            def write(tmp: str) -> None:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **content)

            return write

        cpts = {n: self.bn_.cpt(n).toarray() for n in self.variables_}
        _atomic(paths["network.bif"], self.bn_.saveBIF)
        _atomic(paths["cpts.npz"], npz_writer(cpts))
        _atomic(paths["discretizers.npz"], npz_writer(arrays))
        counts = getattr(self, "counts_", None)
        checked = list(_DATA_FILES)
        if counts is not None:
            _atomic(os.path.join(directory, _COUNTS), npz_writer(dict(counts)))
            checked.append(_COUNTS)
        elif os.path.exists(os.path.join(directory, _COUNTS)):
            os.remove(os.path.join(directory, _COUNTS))  # a stale file of an earlier save must not pair with this one
        meta = {
            "format": _FORMAT,
            "version": _VERSION,
            "target": self.target,
            "params": {
                "prior": self.prior,
                "ess": float(self.ess),
                "max_parents": self.max_parents,
                "forbidden": [list(a) for a in self.forbidden],
                "mandatory": [list(a) for a in self.mandatory],
                "soft_evidence": self.soft_evidence,
                "random_state": self.random_state if isinstance(self.random_state, (int, type(None))) else None,
            },
            "variables": meta_vars,
            "sha256": {f: _sha256(os.path.join(directory, f)) for f in checked},
        }

        def write_json(tmp: str) -> None:
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(meta, fh, indent=1)

        _atomic(paths["network.json"], write_json)

    @classmethod
    def load(cls, directory: str | os.PathLike) -> NetworkFiles:
        """Read a network written by `save`; CorruptFileError if a file is unreadable or mismatched."""
        directory = os.fspath(directory)
        paths = {f: os.path.join(directory, f) for f in _FILES}
        for f, p in paths.items():
            if not os.path.isfile(p):
                raise CorruptFileError(f"{f} is missing from the saved network directory")
        try:
            with open(paths["network.json"], encoding="utf-8") as fh:
                meta = json.load(fh)
            if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
                raise CorruptFileError(f"network.json is not a {_FORMAT} v{_VERSION} file")
            for f in _DATA_FILES + ((_COUNTS,) if _COUNTS in meta["sha256"] else ()):
                path = os.path.join(directory, f)
                if not os.path.isfile(path):
                    raise CorruptFileError(f"{f} is missing from the saved network directory")
                if _sha256(path) != meta["sha256"][f]:
                    raise CorruptFileError(f"{f} does not match the checksum in network.json")
            counts = _read_counts(directory) if _COUNTS in meta["sha256"] else None
            variables, cards = [], {}
            with np.load(paths["discretizers.npz"], allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
            with np.load(paths["cpts.npz"], allow_pickle=False) as npz:
                cpts = {k: npz[k] for k in npz.files}
            discretizers = {}
            for entry in meta["variables"]:
                name = entry["name"]
                cards[name] = int(entry["n_states"])
                if entry["kind"] == "discrete":
                    variables.append(Variable.discrete(name, entry["states"]))
                    continue
                prefix = f"{name}."
                state = dict(entry["discretizer"])
                state["arrays"] = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
                disc = SoftDiscretizer.from_state(state)
                if disc.n_states_ != cards[name] or disc.n_features_in_ != int(entry["dim"]):
                    raise CorruptFileError(f"the discretiser of {name!r} does not match its variable")
                discretizers[name] = disc
                variables.append(Variable.continuous(name, int(entry["dim"]), clone(disc)))
            params = meta["params"]
            net = cls(
                variables,
                meta["target"],
                prior=params["prior"],
                ess=params["ess"],
                max_parents=params["max_parents"],
                forbidden=[tuple(a) for a in params["forbidden"]],
                mandatory=[tuple(a) for a in params["mandatory"]],
                soft_evidence=params["soft_evidence"],
                random_state=params["random_state"],
            )
            spec = net._spec()
        except CorruptFileError:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CorruptFileError(f"cannot read the saved network in {directory!r}: {exc}") from exc
        try:
            bn = gum.loadBN(paths["network.bif"])
        except gum.GumException as exc:
            raise CorruptFileError(f"network.bif is not a readable BIF file: {exc}") from exc
        bn_cards = {bn.variable(i).name(): bn.variable(i).domainSize() for i in bn.nodes()}
        if bn_cards != cards or set(cpts) != set(cards):
            raise CorruptFileError(f"network.bif variables {bn_cards} do not match network.json {cards}")
        for name, exact in cpts.items():
            tensor = bn.cpt(name)
            approx = tensor.toarray()
            if exact.shape != approx.shape or not np.allclose(exact, approx, rtol=0, atol=1e-6):
                raise CorruptFileError(f"the CPT of {name!r} in cpts.npz does not match network.bif")
            tensor.fillWith(exact.ravel().tolist())  # restore float64 precision lost by the reader
        if counts is not None and (set(counts) != set(cpts) or any(counts[n].shape != cpts[n].shape for n in cpts)):
            raise CorruptFileError("counts.npz does not match the network's CPTs")
        net.counts_ = counts
        net.bn_ = bn
        net.variables_ = spec
        net.discretizers_ = discretizers
        net.cardinalities_ = {n: cards[n] for n in spec}
        target = spec[net.target]
        net.classes_ = target.states if target.kind == "discrete" else tuple(range(cards[net.target]))
        net._reset_caches()
        return net
