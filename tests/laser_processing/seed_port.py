"""The oracle: a literal port of the seed's laser processing (thesis App. B, ``LASER_PROCESSING``,
class ``staticObst_class``) as plain Python loops, without ROS.

Kept literal: the validity test ``0.15 < r < 25``, the 0.202 m laser offset, the cluster
threshold 0.15 m, the merge threshold 1.0 m, the loops of ``callback_laser``, ``mergeObstacles``,
``nearestObstacle`` and ``calculate_Oc/Ob/Op/Os``, and the seed's names. The changes, each marked
``CHANGE`` where it is made, are the ones ``services/laser_processing/processing.py`` makes (its
docstring gives the reasons):

1. clusters split where consecutive *kept* ranges jump (docs/design.md#laser-processing) and, with
   ``split_at_dropouts``, also where beams were dropped between two kept ones; ids start at 0;
2. merging visits every pair of distinct clusters once and relabels transitively;
3. the nearest obstacle is every point carrying its id, not one run of indices;
4. ``calculate_Oc`` starts from +inf, not from ``msg.range_max``;
5. ``calculate_Op`` leaves out P_i == O_c only (the seed: every P_i with O_c's x);
6. O_b from the points within ``barycentre_radius`` of O_c when ``barycentre == "local"``;
7. the count returned is the number of obstacles after merging (the seed publishes the number
   of range jumps);
8. ``calculate_Os`` leaves out O_b and O_p when they lie inside the robot's footprint
   (``footprint_radius``; 0, the default, keeps the seed's choice).

This file imports nothing of the project: ``services/laser_processing/bench.py`` loads it by its
path to time the seed against the vectorised code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy

LASER_X_M = 0.202
RANGE_MIN_VALID_M = 0.15
RANGE_MAX_VALID_M = 25
PC_THRESHOLD_M = 0.15
MERGE_THRESHOLD_M = 1.0


class Scan(NamedTuple):
    """The fields of a sensor_msgs/LaserScan the seed reads; ``ranges`` as rospy gives them,
    Python floats."""

    ranges: Sequence[float]
    angle_min: float
    angle_increment: float
    range_max: float


class StaticObst:  # the seed's staticObst_class, its publishers and its print("Laser") left out
    def __init__(
        self,
        barycentre: str = "all",
        barycentre_radius: float = 1.5,
        split_at_dropouts: bool = True,
        footprint_radius: float = 0.0,
    ) -> None:
        self.footprintRadius = footprint_radius
        self.barycentre = barycentre
        self.barycentreRadius = barycentre_radius
        self.splitAtDropouts = split_at_dropouts
        # Threshold used to cluster point clouds
        self.pcThreshold = PC_THRESHOLD_M
        # Threshold to merge the obstacles
        self.mergeThreshold = MERGE_THRESHOLD_M
        # Points Oc, Ob, Op, Os [x,y,distance,theta]
        self.oc = [0.0, 0.0, float("inf"), 0.0]
        self.ob = [0.0, 0.0, float("inf"), 0.0]
        self.op = [float("inf"), float("inf"), float("inf"), 0.0]
        self.os = [0.0] * 4
        self.spiralCenter = [0.0] * 2
        self.obstaclePoints: list[tuple[float, float]] = []
        self.numberOfMergedObstacles = 0

    def callback_laser(self, msg: Scan) -> None:
        # Update laser parameters
        self.increment = msg.angle_increment
        self.size = len(msg.ranges)
        self.range_max = msg.range_max
        self.angle_min = msg.angle_min
        # Clear the lists
        self.cartesian_points: list[list[float]] = []
        self.polar_points: list[list[float]] = []
        self.pointsIdentifiers: list[int] = []  # number to identify the obstacle of the point
        self.numberOfObstacle = 0
        Xlist = []
        Ylist = []
        Dlist = []
        Tlist = []
        # CHANGE 1: the seed tests abs(msg.ranges[i-1] - msg.ranges[i]) >= pcThreshold (for
        # i != 0), i-1 the previous RAW beam, possibly a dropped one: it splits after an inf, too
        # far or negative beam (after a too near one unless within the threshold) and never
        # after a NaN. The port compares with the previous KEPT range (step 2) and,
        # with splitAtDropouts, also splits where that kept beam is not i-1 (one or more beams
        # dropped between): the seed's split after an inf, whatever encodes "no return".
        previous = None
        previousIndex = 0
        # For each point of the laser scan
        for i in range(self.size):
            # To not take into account the robot points and infinity
            if msg.ranges[i] > RANGE_MIN_VALID_M and msg.ranges[i] < RANGE_MAX_VALID_M:
                # Count the number of obstacles based on a distance criteria
                if previous is not None and (
                    abs(previous - msg.ranges[i]) >= self.pcThreshold
                    or (self.splitAtDropouts and i - previousIndex > 1)
                ):
                    self.numberOfObstacle += 1
                previous = msg.ranges[i]
                previousIndex = i
                # Allocate the obstacle number to the point
                self.pointsIdentifiers.append(self.numberOfObstacle)
                # Polar angle in the laser frame
                theta_laser = self.increment * i + self.angle_min
                # Cartesian coordinates in the robot frame
                # X + 0.202 to express the coordinates in the robot frame
                Xpoint = msg.ranges[i] * math.cos(theta_laser) + LASER_X_M
                Ypoint = msg.ranges[i] * math.sin(theta_laser)
                # Polar coordinates in the robot frame
                distance_robot = math.sqrt((Xpoint**2) + (Ypoint**2))
                theta_robot = numpy.arctan2(Ypoint, Xpoint)
                # Save the coordinates
                Xlist.append(Xpoint)
                Ylist.append(Ypoint)
                Dlist.append(distance_robot)
                Tlist.append(theta_robot)
        # [0][]:x, [1][]:y, [][i]
        self.cartesian_points.append(Xlist)
        self.cartesian_points.append(Ylist)
        self.polar_points.append(Dlist)
        self.polar_points.append(Tlist)
        # If there is an obstacle in the field of view of the robot
        if len(self.cartesian_points[0]) > 0:
            # Merge close obstacles
            self.mergeObstacles()
            # Select the nearest obstacle
            self.nearestObstacle()
            # Compute the closest point
            self.calculate_Oc()
            # Compute the barycenter
            self.calculate_Ob()
            # Compute the closest virtual point
            self.calculate_Op()
            # Compute the spiral center
            self.calculate_Os()
            # Update the spiral center message
            self.spiralCenter[0] = self.os[2]
            self.spiralCenter[1] = self.os[3]
        else:
            # Update the spiral center message
            self.spiralCenter = [float("NaN")] * 2
            # Update the points coordinates
            self.oc = [float("NaN")] * 4
            self.ob = [float("NaN")] * 4
            self.op = [float("NaN")] * 4
            self.os = [float("NaN")] * 4
            self.obstaclePoints = []
            self.numberOfMergedObstacles = 0

    def mergeObstacles(self) -> None:  # noqa: N802
        # Lists of point list organized by identifier
        Xid = []
        Yid = []
        # Point list for one identifier
        X: list[float] = []
        Y: list[float] = []
        # Current identifier
        # CHANGE 1: ids start at 0 (the seed starts at 1, and with a first id of 0 its first
        # list is empty: Xid[c] then holds id c - 1 while the pairs below name id c + 1).
        currentId = 0
        # Split the points based on their obstacle identifier
        for i in range(len(self.pointsIdentifiers)):
            # Check if other obstacle
            if self.pointsIdentifiers[i] != currentId:
                # Add a new list
                Xid.append(X)
                Yid.append(Y)
                # Update the current identifier
                currentId = self.pointsIdentifiers[i]
                # Clear list
                X = []
                Y = []
            # Include the point in the list
            X.append(self.cartesian_points[0][i])
            Y.append(self.cartesian_points[1][i])
        # Add the last point list
        if len(X):
            Xid.append(X)
            Yid.append(Y)
        # List of couple to merge
        groupListObstacle = []
        # Compute the minimal distance between the clusters
        # CHANGE 2 (the fix of step 4): every pair of distinct clusters once. The seed
        # loops `for c1 in range(self.numberOfObstacle - 1): for c2 in range(c1, ...)`, pairing
        # each cluster with itself and stopping one short when the ids start at 0.
        nbClusters = len(Xid)
        for c1 in range(nbClusters):
            for c2 in range(c1 + 1, nbClusters):
                # Number of points in each cluster
                nbElmt1 = len(Xid[c1])
                nbElmt2 = len(Xid[c2])
                # Point identifier in the cluster
                p1 = 0
                p2 = 0
                computing = True
                while computing:
                    # Compute the distance
                    dist = math.sqrt(
                        (Xid[c1][p1] - Xid[c2][p2]) ** 2 + (Yid[c1][p1] - Yid[c2][p2]) ** 2
                    )
                    # Check merging condition
                    if dist < self.mergeThreshold:
                        # Stop for these two clusters
                        computing = False
                        # Save the couple id to be merged
                        groupListObstacle.append([c1, c2])
                    else:
                        # Consider next points
                        p2 += 1
                        if p2 == nbElmt2:
                            p1 += 1
                            p2 = 0
                            if p1 == nbElmt1:
                                # Stop for these two clusters
                                computing = False
        # Update the identifier list
        # CHANGE 2: relabel transitively, each id to the smallest id it is linked to. The seed's
        # `for couple in reversed(groupListObstacle)` relabels couple[1] as couple[0], which loses
        # a link: after [2, 3] relabels 3 as 2, [1, 3] finds no 3 left and 1 stays apart.
        root = list(range(nbClusters))
        changed = True
        while changed:
            changed = False
            for couple in groupListObstacle:
                low = min(root[couple[0]], root[couple[1]])
                for c in couple:
                    if root[c] != low:
                        root[c] = low
                        changed = True
        for n in range(len(self.pointsIdentifiers)):
            self.pointsIdentifiers[n] = root[self.pointsIdentifiers[n]]
        # CHANGE 7: the number of obstacles after merging
        self.numberOfMergedObstacles = len(set(self.pointsIdentifiers))

    def nearestObstacle(self) -> None:  # noqa: N802
        # Look for the shortest distance
        minDist = min(self.polar_points[0])
        # Look for the index of the shortest distance
        idxMinValue = 0
        for index in range(len(self.polar_points[0])):
            if self.polar_points[0][index] == minDist:
                idxMinValue = index
        # Closest obstacle identifier
        idxNearestObstacle = self.pointsIdentifiers[idxMinValue]
        # CHANGE 3: keep every point with that id. The seed keeps the run from the first such
        # point over as many points as carry the id, which after merging non-adjacent clusters
        # holds other obstacles' points and drops some of its own.
        for coords in (*self.cartesian_points, *self.polar_points):
            coords[:] = [
                value
                for value, identifier in zip(coords, self.pointsIdentifiers, strict=True)
                if identifier == idxNearestObstacle
            ]
        # Fill the point cloud
        self.obstaclePoints = []
        for index in range(len(self.cartesian_points[0])):
            self.obstaclePoints.append(
                (self.cartesian_points[0][index], self.cartesian_points[1][index])
            )

    def calculate_Oc(self) -> None:  # noqa: N802
        # Look for the shortest distance
        # CHANGE 4: from +inf (the seed: self.range_max, which a point up to 0.202 m beyond it
        # in the robot frame defeats, leaving index 0)
        minDist = float("inf")
        index = 0
        for i in range(len(self.polar_points[0])):
            if self.polar_points[0][i] < minDist:
                minDist = self.polar_points[0][i]
                index = i
        # Save the coordinates of Oc
        self.oc[0] = self.cartesian_points[0][index]
        self.oc[1] = self.cartesian_points[1][index]
        self.oc[2] = self.polar_points[0][index]
        self.oc[3] = self.polar_points[1][index]

    def calculate_Ob(self) -> None:  # noqa: N802
        # Sum the coordinates of the obstacle points
        xSum = ySum = 0
        nbPoints = 0
        for i in range(len(self.cartesian_points[0])):
            # CHANGE 6: with "local", only the points within barycentreRadius of Oc
            if self.barycentre == "local":
                dist = math.sqrt(
                    (self.cartesian_points[0][i] - self.oc[0]) ** 2
                    + (self.cartesian_points[1][i] - self.oc[1]) ** 2
                )
                if not dist <= self.barycentreRadius:
                    continue
            xSum += self.cartesian_points[0][i]
            ySum += self.cartesian_points[1][i]
            nbPoints += 1
        # Save the coordinates of Ob
        self.ob[0] = xSum / nbPoints
        self.ob[1] = ySum / nbPoints
        self.ob[2] = math.sqrt(self.ob[0] ** 2 + self.ob[1] ** 2)
        self.ob[3] = numpy.arctan2(self.ob[1], self.ob[0])

    def calculate_Op(self) -> None:  # noqa: N802
        # Coordinates of point Oc
        x_Oc = self.oc[0]
        y_Oc = self.oc[1]
        # Robot coordinates in the robot frame
        X_Robot = 0.0
        Y_Robot = 0.0
        # List to store the Op candidates
        candidates = []
        # Include the Oc point
        candidates.append(self.oc)
        # Compute Op for each point of the obstacle
        for x_Obstacle, y_Obstacle in zip(
            self.cartesian_points[0], self.cartesian_points[1], strict=True
        ):
            # Projection of the robot center on the Oc-obstacle line
            # CHANGE 5: leave out Oc itself (the seed: `if(x_Obstacle != x_Oc)`)
            if x_Obstacle != x_Oc or y_Obstacle != y_Oc:
                # OcOo Vector
                Vco = [x_Obstacle - x_Oc, y_Obstacle - y_Oc]
                # OcOr vector
                Vcr = [X_Robot - x_Oc, Y_Robot - y_Oc]
                # Project Vcr onto values_Oc
                num = Vcr[0] * Vco[0] + Vcr[1] * Vco[1]
                den = Vco[0] * Vco[0] + Vco[1] * Vco[1]
                res = num / den
                v = [Vco[0] * res, Vco[1] * res]
                # Point projected onto the line
                P = [x_Oc + v[0], y_Oc + v[1]]
                # Polar coordinates of the candidates
                distance = math.sqrt(P[0] ** 2 + P[1] ** 2)
                theta = numpy.arctan2(P[1], P[0])
                # Check if the point belongs to the segment
                if x_Obstacle > x_Oc:
                    if y_Obstacle > y_Oc:
                        if (
                            P[0] <= x_Obstacle
                            and P[0] >= x_Oc
                            and P[1] <= y_Obstacle
                            and P[1] >= y_Oc
                        ):
                            candidates.append([P[0], P[1], distance, theta])
                    else:
                        if (
                            P[0] <= x_Obstacle
                            and P[0] >= x_Oc
                            and P[1] <= y_Oc
                            and P[1] >= y_Obstacle
                        ):
                            candidates.append([P[0], P[1], distance, theta])
                else:
                    if y_Obstacle > y_Oc:
                        if (
                            P[0] <= x_Oc
                            and P[0] >= x_Obstacle
                            and P[1] <= y_Obstacle
                            and P[1] >= y_Oc
                        ):
                            candidates.append([P[0], P[1], distance, theta])
                    else:
                        if (
                            P[0] <= x_Oc
                            and P[0] >= x_Obstacle
                            and P[1] <= y_Oc
                            and P[1] >= y_Obstacle
                        ):
                            candidates.append([P[0], P[1], distance, theta])
        # Look for the shortest distance
        minDist = float("inf")
        index = 0
        for i in range(len(candidates)):
            if candidates[i][2] < minDist:
                minDist = candidates[i][2]
                index = i
        # Save the coordinates of Op
        self.op[0] = candidates[index][0]
        self.op[1] = candidates[index][1]
        self.op[2] = candidates[index][2]
        self.op[3] = candidates[index][3]

    def calculate_Os(self) -> None:  # noqa: N802
        # Look for the shortest distance
        minDist = float("inf")
        index = 0
        # CHANGE 8: O_b and O_p only from outside the footprint (O_c always)
        candidates = [self.oc]
        for point in (self.ob, self.op):
            if point[2] >= self.footprintRadius:
                candidates.append(point)
        for i in range(len(candidates)):
            if candidates[i][2] < minDist:
                minDist = candidates[i][2]
                index = i
        # Save the coordinates of Os
        self.os[0] = candidates[index][0]
        self.os[1] = candidates[index][1]
        self.os[2] = candidates[index][2]
        self.os[3] = candidates[index][3]


def _point(values: list[float]) -> tuple[float, float] | None:
    return None if math.isnan(values[0]) else (values[0], values[1])


def seed_spiral_center(
    ranges: Sequence[float],
    angle_min: float,
    angle_increment: float,
    range_max: float = 10.0,
    barycentre: str = "all",
    barycentre_radius: float = 1.5,
    split_at_dropouts: bool = True,
    footprint_radius: float = 0.0,
) -> dict[str, Any]:
    """One scan through the port: ``oc``, ``ob``, ``op``, ``os`` as (x, y) or None,
    ``n_obstacles`` and ``obstacle_points`` (a list of (x, y)), as the vectorised result."""
    node = StaticObst(barycentre, barycentre_radius, split_at_dropouts, footprint_radius)
    node.callback_laser(Scan([float(r) for r in ranges], angle_min, angle_increment, range_max))
    return {
        "oc": _point(node.oc),
        "ob": _point(node.ob),
        "op": _point(node.op),
        "os": _point(node.os),
        "n_obstacles": node.numberOfMergedObstacles,
        "obstacle_points": list(node.obstaclePoints),
    }
