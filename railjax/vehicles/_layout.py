"""`StateLayout`: the single source of truth for the names and order of a model's states."""

import dataclasses

import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """Names of a model's states, in order. Static (hashable), so it can sit on a model
    that is passed through `jax.jit`.

    Second-order coordinates come first, then their velocities (named `d<name>`), then
    first-order internal states (damper elongations of series spring-dampers).

    **Arguments:**

    - `coordinates`: names of the generalised coordinates, e.g. `("y_ws1", "psi_ws1")`.
    - `internal`: names of first-order internal states, e.g. `("s_yd1",)`.
    - `even`: names (coordinates or internal states) that keep their sign under the mirror
        map `y -> -y` of the track (vertical and pitch motion); all others change sign.
    - `swap`: pairs of states exchanged by the mirror map (left/right dampers).

    !!! example

        ```python
        layout = StateLayout(("y_ws", "psi_ws"))
        layout.names        # ('y_ws', 'psi_ws', 'dy_ws', 'dpsi_ws')
        layout.index("dy_ws")   # 2
        layout.split(y)["psi_ws"]
        ```
    """

    coordinates: tuple[str, ...]
    internal: tuple[str, ...] = ()
    even: tuple[str, ...] = ()
    swap: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        names = self.names
        if len(set(names)) != len(names):
            raise ValueError(f"StateLayout has duplicate state names: {names}.")

    @property
    def names(self) -> tuple[str, ...]:
        return self.coordinates + tuple("d" + c for c in self.coordinates) + self.internal

    @property
    def size(self) -> int:
        return 2 * len(self.coordinates) + len(self.internal)

    @property
    def n_dof(self) -> int:
        return len(self.coordinates)

    def index(self, name: str) -> int:
        """Position of the state `name` in the state vector."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(
                f"Unknown state {name!r}; this layout has {self.names}."
            ) from None

    def split(self, y) -> dict:
        """`{name: y[..., i]}` for every state."""
        return {n: y[..., i] for i, n in enumerate(self.names)}

    def positions(self, y):
        return y[..., : self.n_dof]

    def velocities(self, y):
        return y[..., self.n_dof : 2 * self.n_dof]

    def internal_states(self, y):
        return y[..., 2 * self.n_dof :]

    def mirror_signs(self):
        """`+1`/`-1` per state: the mirror image of a motion `y` is `mirror_signs() * y`."""
        even = set(self.even) | {"d" + e for e in self.even}
        return jnp.asarray([1.0 if n in even else -1.0 for n in self.names])

    def mirror(self, y):
        """Mirror image of the state `y` under `y -> -y` of the track: sign flips of the odd
        states and left/right exchange of the `swap` pairs."""
        perm = list(range(self.size))
        for a, b in self.swap:
            ia, ib = self.index(a), self.index(b)
            perm[ia], perm[ib] = ib, ia
        return self.mirror_signs() * y[..., jnp.asarray(perm)]

    def zeros(self):
        return jnp.zeros(self.size, dtype=float)

    def vector(self, **values) -> "jnp.ndarray":
        """A state vector that is zero except for the named entries."""
        y = self.zeros()
        for name, v in values.items():
            y = y.at[self.index(name)].set(v)
        return y
