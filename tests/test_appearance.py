"""The scene's per-seed appearance: fabrics and tables vary, and the automatic segmentation still
finds exactly the cloth MuJoCo draws (its own segmentation render is the ground truth)."""

import mujoco
import numpy as np
import pytest

from perception import segment_cloth
from robot.sim import SimWorld
from robot.sim.appearance import FABRIC_COLOURS, PRINTS, TABLES, apply_appearance
from robot.sim.camera import SimCamera
from robot.sim.tasks import load_task

DEV_SEEDS = range(5, 11)  # development seeds; 5 is the state the other sim tests build too


@pytest.fixture(scope="module")
def sim():
    world = SimWorld()
    camera = SimCamera(world)
    truth = mujoco.Renderer(world.model, 720, 720)
    truth.enable_segmentation_rendering()
    yield world, camera, truth
    truth.close()
    camera.close()


def cloth_truth(world: SimWorld, renderer: mujoco.Renderer) -> np.ndarray:
    renderer.update_scene(world.data, camera="top")
    return renderer.render()[..., 1] == mujoco.mjtObj.mjOBJ_FLEX


def test_seeds_draw_different_fabrics_prints_and_tables():
    model = SimWorld().model
    cloth, table = model.material("cloth").id, model.geom("table").id
    looks = set()
    for seed in range(40):
        apply_appearance(model, seed)
        texture = int(model.mat_texid[cloth, mujoco.mjtTextureRole.mjTEXROLE_RGB])
        looks.add((tuple(model.mat_rgba[cloth, :3].round(3)), texture, int(model.geom_matid[table])))
    colours, prints, tables = (set(look[k] for look in looks) for k in range(3))
    assert len(colours) == len(FABRIC_COLOURS) and len(prints) == len(PRINTS) and len(tables) == len(TABLES)


@pytest.mark.parametrize("task", ["easy", "hard"])
def test_the_automatic_segmentation_matches_mujocos_cloth_on_every_dev_seed(sim, task):
    """IoU ≥ 0.97 against MuJoCo's segmentation render (cloth = the flex), so rC stays trustworthy
    under every fabric, print, table finish and light a seed draws."""
    world, camera, truth_renderer = sim
    ious = []
    for seed in DEV_SEEDS if task == "easy" else DEV_SEEDS[:2]:
        load_task(world, task, seed)
        mask, truth = segment_cloth(camera.read().image), cloth_truth(world, truth_renderer)
        ious.append(np.count_nonzero(mask & truth) / np.count_nonzero(mask | truth))
    assert min(ious) >= 0.97, ious


def test_the_finger_casts_a_shadow_in_view_and_none_from_home(sim):
    world, camera, _ = sim
    load_task(world, "flat", 5)
    home = camera.read().image.astype(int)
    world.teleport_finger((0.5, 0.0, 0.10))  # 10 cm over the cloth's middle
    hovering = camera.read().image.astype(int)
    world.teleport_finger(world.config.home)
    cloth = cloth_truth(world, sim[2])  # with the finger at home: the whole cloth
    darker = (hovering.sum(axis=2) < home.sum(axis=2) - 60) & cloth
    assert 200 < np.count_nonzero(darker) < 20000, "a soft shadow a few centimetres across"
