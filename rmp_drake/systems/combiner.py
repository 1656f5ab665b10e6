"""``PullbackCombiner``: the LeafSystem that pulls every leaf kind's RMPs back to the root
and resolves ``q̈ = M⁺f`` (docs/math.md §1.3), in one cache entry both of its outputs read."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from rmp_drake.core.rmp import (
    RESOLVE_RCOND,
    _resolve_valid,
    resolve,
)
from rmp_drake.core.tree import (
    RootSolution,
    pullback_terms,
)
from rmp_drake.systems.finite_checks import (
    all_finite,
    raise_if_non_finite,
)


class PullbackCombiner(LeafSystem):
    """Pulls every leaf kind's RMPs back to the root and resolves ``q̈ = M⁺f``.

    .. pydrake_system::

        name: PullbackCombiner
        input_ports:
        - state
        - rmp_<kind> (one per leaf kind)
        output_ports:
        - desired_acceleration
        - root_rmp

    ``desired_acceleration`` is ``q̈`` (``nv``); ``root_rmp`` a
    :class:`~rmp_drake.core.tree.RootSolution` (``q̈``, ``f``, ``M``). Both read one cache
    entry, so the pullback runs once per step. A non-finite ``state`` raises
    ``RuntimeError`` naming the port before anything is computed.

    Args:
        nq: Number of positions.
        nv: Number of velocities (the root dimension).
        kinds: Names of the leaf kinds; input ``rmp_<kind>`` is declared for each.
        rcond: Resolve's pseudo-inverse cut-off.
    """

    def __init__(self, nq: int, nv: int, kinds: list[str], rcond: float = RESOLVE_RCOND) -> None:
        super().__init__()
        self.nv, self.rcond = nv, rcond
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self._rmps = {
            k: self.DeclareAbstractInputPort(f"rmp_{k}", AbstractValue.Make(None)) for k in kinds
        }
        tickets = {
            self.input_port_ticket(p.get_index()) for p in [self._state, *self._rmps.values()]
        }
        self._root = self.DeclareCacheEntry(
            "root_rmp",
            ValueProducer(allocate=self._allocate_root, calc=self._calc_root),
            prerequisites_of_calc=tickets,
        )
        root_ticket = {self._root.ticket()}
        self.DeclareVectorOutputPort(
            "desired_acceleration",
            BasicVector(nv),
            lambda c, out: out.SetFromVector(self._root.Eval(c).qdd),
            prerequisites_of_calc=root_ticket,
        )
        self.DeclareAbstractOutputPort(
            "root_rmp",
            self._allocate_root,
            lambda c, out: out.set_value(self._root.Eval(c)),
            prerequisites_of_calc=root_ticket,
        )

    def _allocate_root(self) -> AbstractValue:
        nv = self.nv
        return AbstractValue.Make(RootSolution(np.zeros(nv), np.zeros(nv), np.zeros((nv, nv))))

    def _calc_root(self, context, cache_value) -> None:
        state = self._state.Eval(context)
        if not all_finite(state):
            raise_if_non_finite("PullbackCombiner", "state", state=state)
        inputs = []  # (kind, TaskSpaceRmp)
        for kind, port in self._rmps.items():
            value = port.Eval(context)
            if isinstance(value, list):
                inputs += [(kind, rmp) for rmp in value]
            else:
                inputs.append((kind, value))
        # Every kind contributes rows J, g = f − M J̇v and M J, stacked so that Σ Jᵀg and Σ JᵀMJ
        # over all the kinds are one product each. Identity maps (docs/math.md §1.3: J = I,
        # J̇v = 0) contribute (I, f, M) as they are, without products.
        Js, gs, MJs = [], [], []
        for _, rmp in inputs:
            K, m, nv = rmp.J.shape
            if rmp.identity:
                g, MJ = rmp.f, rmp.M
            else:
                g, MJ = pullback_terms(rmp.f, rmp.M, rmp.J, rmp.Jdot_v)
            Js.append(rmp.J.reshape(K * m, nv))
            gs.append(g.reshape(K * m))
            MJs.append(MJ.reshape(K * m, nv))
        if not Js:  # no leaf kinds: the zero RMP
            f, M = np.zeros(self.nv), np.zeros((self.nv, self.nv))
        else:
            if len(Js) == 1:
                J_all, g_all, MJ_all = Js[0], gs[0], MJs[0]
            else:
                J_all, g_all, MJ_all = np.concatenate(Js), np.concatenate(gs), np.concatenate(MJs)
            f, M = J_all.T @ g_all, J_all.T @ MJ_all
        # One check of the sums instead of one per input: a non-finite input makes them
        # non-finite (NaN and inf propagate through the pullback); only then is the
        # offending input looked for, to name its port.
        if all_finite(f, M):
            qdd = _resolve_valid(f, M, self.rcond)  # (resolve without re-checking)
        else:
            for kind, rmp in inputs:
                raise_if_non_finite("PullbackCombiner", f"rmp_{kind}", f=rmp.f, M=rmp.M)
            qdd = resolve(f, M, self.rcond)  # finite inputs that overflowed: it raises
        cache_value.set_value(RootSolution(qdd, f, M))
