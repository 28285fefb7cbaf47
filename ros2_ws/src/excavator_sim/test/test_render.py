"""render_gif: a run's states to a GIF through the scene's offscreen renderer."""
from excavator_sim.render import main, n_particles_of, write_gif
from excavator_sim.scene import Scene, SceneConfig
import numpy as np


def _states(n_particles: int = 10):
    scene = Scene(SceneConfig(n_particles=n_particles, settle_time=0.0))
    states = [scene.state_vector()]
    scene.step(50)
    states.append(scene.state_vector())
    return states


def test_a_gif_is_written_from_state_vectors(tmp_path):
    states = _states()
    assert n_particles_of(states[0]) == 10
    gif = write_gif(tmp_path / 'r.gif', states, 10, width=160, height=120)
    assert gif.read_bytes()[:6] in (b'GIF89a', b'GIF87a')


def test_the_command_reads_states_and_refuses_a_bad_file(tmp_path, capsys):
    np.savez_compressed(tmp_path / 's.npz', states=np.vstack(_states()))
    assert main([str(tmp_path / 's.npz'), str(tmp_path / 'r.gif'), '--width', '160',
                 '--height', '120']) == 0
    assert (tmp_path / 'r.gif').read_bytes()[:3] == b'GIF'
    (tmp_path / 'bad.npz').write_bytes(b'not an npz')
    assert main([str(tmp_path / 'bad.npz'), str(tmp_path / 'x.gif')]) == 2
    assert 'cannot read states' in capsys.readouterr().err
    assert not (tmp_path / 'x.gif').exists()
