"""The human hand as handmap sees it: the glove emulator's scripted motions, keypoint layouts and files, the palm
frame, the keypoint inputs (files, video, camera)."""
