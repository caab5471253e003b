"""Scene geometry (one palette for screen and paper), off-screen pictures, PDF reports: no Qt."""
