"""The robot cell: MuJoCo UR5 scene, Pinocchio kinematics, Ruckig motion, robot tasks.

Modules (imported on demand, so ``import twin`` stays light):
``description`` (URDF and tool paths, one place), ``scene`` (``Cell``),
``kinematics`` (``Kinematics``, ``IKResult``), ``motion`` (``JointMotion``),
``task_executor`` (``RobotTaskExecutor``, ``ToolAction``, ``TimedToolAction``)
and ``checks`` (``check_reachability``).
"""
