"""Built-in grasp criteria (``pivotfeed.grasp_criteria``), one module each."""
