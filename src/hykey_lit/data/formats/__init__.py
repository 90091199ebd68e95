"""The on-disk formats and their validation: scenes (``open_scene``), frames, calibration, poses, frame logs, the RGB
camera, split files, band stats files, and the writers that make them (tests, the generator, the converter)."""
