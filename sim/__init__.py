"""The MuJoCo world: office scenes, a Pioneer-like robot, its sonar ring and stereo cameras."""
