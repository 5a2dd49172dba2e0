# One 2D keypoint in image pixels (x right, y down, origin at the top-left
# corner of the top-left pixel), in the distorted (raw) image.
#
# Missing: x = y = NaN and confidence = 0.
# Detector output: confidence is the model's score for this keypoint, in [0, 1].
# Ground truth: confidence = 1 where the keypoint is visible, 0 where it lies
# inside the image but is occluded (x, y still given), and x = y = NaN where it
# projects outside the image or behind the camera.
float32 x
float32 y
float32 confidence
