"""Steps that cannot give a trustworthy result are refused with the fix: a step longer than the sampling interval,
a step too small to ever finish, and a spin-up whose tip leaves the beam's reach."""

import pytest
import warp as wp

from warpnet.beams.spinup import run_spin_up
from warpnet.core.checks import substeps_per_frame
from warpnet.core.sim import NonFiniteStateError

wp.config.quiet = True


@pytest.mark.parametrize("integrator", ["rk4", "bdf2", "symplectic-euler"])
def test_a_step_longer_than_a_sample_is_refused(integrator):
    with pytest.raises(ValueError, match=r"dt = 10 s is longer than the sampling interval sample_dt = 0.01 s"):
        run_spin_up("chain", integrator=integrator, dt=10.0, duration=0.05, out_dir=None, usd=False, plot=False)


def test_a_chosen_tiny_step_is_named_not_the_network():
    with pytest.raises(ValueError, match=r"choose dt >= 1e-09 s") as err:
        run_spin_up("chain", dt=1e-12, duration=0.05, out_dir=None, usd=False, plot=False)
    assert "masses" not in str(err.value)
    with pytest.raises(ValueError, match=r"too stiff or too light"):  # from a stability limit: the network's fault
        substeps_per_frame(0.01, 1e-12)


def test_a_tip_beyond_the_beams_reach_is_refused():
    """The literal RK1 at 0.01 s cannot follow a 300 rad/s spin-up: Y(t) runs off (finite, so no guard trips)."""
    with pytest.raises(NonFiniteStateError, match=r"beyond the beam's reach .* the rk1 step dt = 0.01 s"):
        run_spin_up(
            "chain", integrator="rk1", dt=0.01, duration=1.0, omega=300.0, ramp=0.5, out_dir=None, usd=False, plot=False
        )
