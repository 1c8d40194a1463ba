"""Image features: HOG in torch (SPEC §4)."""

from fusionnet.features.hog import HOG, extract_patches, hog_patches

__all__ = ["HOG", "extract_patches", "hog_patches"]
