"""Small participants for the coupling tests: their whole state is their exchange."""
import math


class StoredParticipant:
    """A participant whose state is the contents of its ``exchange`` (a
    :class:`coupling.Exchange`): no time step limit, and ``step`` changes
    nothing unless a subclass says otherwise."""

    name = "stored"
    exchange = None

    def max_dt(self):
        return math.inf

    def step(self, dt):
        pass

    def save_state(self):
        return self.exchange.snapshot()

    def load_state(self, state):
        self.exchange.restore(state)
