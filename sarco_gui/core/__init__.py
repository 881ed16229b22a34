"""Geometry core: frames and transforms, the point-cloud pipeline, circle and arc fitting.

numpy and scipy only (an import-linter contract keeps it so), so everything here runs headless, in
tests and in researchers' notebooks without Qt, open3d or device libraries.
"""
