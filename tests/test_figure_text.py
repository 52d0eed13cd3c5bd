from vehrecon_jax.figure_text import without_machine_paths


def test_absolute_paths_lose_their_folders():
    command = "vehrecon learn-weights --root /tmp/b/learn_scenes --out=/work/main/w.toml -v"
    assert without_machine_paths(command) == (
        "vehrecon learn-weights --root .../learn_scenes --out=.../w.toml -v"
    )


def test_relative_paths_and_words_stay():
    text = "experiments/configs/full.toml and 0.5/1 and a/b"
    assert without_machine_paths(text) == text
