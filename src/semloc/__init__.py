"""semloc — semantic localization in a hierarchical topological model.

Layers (each imports only the ones before it):

1. :mod:`semloc.core`       docs/model.md's math on numpy/scipy (no ROS, no I/O but map files)
2. :mod:`semloc.perception` object and scene recognizers (OpenCV, scikit-learn), training
3. :mod:`semloc.drivers`    OpenNI-style camera drivers (OpenNI2, MCAP replay)
4. :mod:`semloc.pipeline`   frames in, posteriors out (joins 1–3), no ROS
5. adapters: :mod:`semloc.ros`, :mod:`semloc.bridge`, :mod:`semloc.cli`

:mod:`semloc.sim` (simulated RGB-D recordings) and :mod:`semloc.report`
(figures) are tools beside layer 4.
"""
__version__ = "0.1.0"
