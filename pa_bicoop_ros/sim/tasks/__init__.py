"""The simulated bimanual tasks, one module each: the task (scene, randomisation, success) and its
scripted expert. pa_bicoop_ros.sim.task_registry imports every module here and lists the tasks."""
