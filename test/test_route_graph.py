"""The planning graph's components and shortest paths come from networkx (issue 26); these tests
keep its results identical to the hand-written Tarjan and Dijkstra it replaced (kept here as the
reference): the same planning set and, from every source, the same distances and predecessors,
ties included (grids are full of equally short paths)."""

import heapq

import numpy as np
import pytest

from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import MIN_SCC_SHARE, plan_route, planning_graph
from netgen import netgenerate


def _reference_components(nodes, succ):
    """Tarjan's strongly connected components, iterative (the replaced implementation)."""
    index_of, low, on_stack, stack, out, counter = {}, {}, set(), [], [], 0
    for root in nodes:
        if root in index_of:
            continue
        work = [(root, iter(succ.get(root, ())))]
        index_of[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            pushed = False
            for w in it:
                if w not in index_of:
                    index_of[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ.get(w, ()))))
                    pushed = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index_of[w])
            if pushed:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index_of[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def _reference_dijkstra(src, succ, length):
    """The replaced heap Dijkstra: pops by (distance, edge id), strict improvements only."""
    dist, pred, heap, done = {src: 0.0}, {}, [(0.0, src)], set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        for w in succ.get(u, ()):
            nd = d + length[w]
            if nd < dist.get(w, float("inf")):
                dist[w], pred[w] = nd, u
                heapq.heappush(heap, (nd, w))
    return dist, pred


@pytest.fixture(scope="module")
def graphs(tmp_path_factory, grid):
    d = tmp_path_factory.mktemp("route_graph")
    rand = netgenerate(d / "rand.net.xml", "--rand", "--rand.iterations", "120", "--seed", "3",
                       "--bidi-probability", "0.6", "--no-turnarounds")
    square = netgenerate(d / "square.net.xml", "--grid", "--grid.number", "5",
                         "--grid.length", "80")
    return [grid, RoadIndex.from_net(rand), RoadIndex.from_net(square)]


@pytest.mark.slow
def test_components_and_planning_set_match_the_reference(graphs):
    for index in graphs:
        g = planning_graph(index)
        comps = _reference_components(g.edges, g.succ)
        order = {e: i for i, e in enumerate(g.edges)}
        best = max(comps, key=lambda c: (sum(g.length[e] for e in c), -min(order[e] for e in c)))
        share = sum(g.length[e] for e in best) / sum(g.length.values())
        want = sorted(best, key=order.__getitem__) if len(best) >= 2 and share >= MIN_SCC_SHARE \
            else list(g.edges)
        assert g.planning == want


@pytest.mark.slow
def test_shortest_paths_match_the_reference_ties_included(graphs):
    ties = 0
    for index in graphs:
        g = planning_graph(index)
        for src in g.edges:
            dist, pred = g.shortest_from(src)
            ref_dist, ref_pred = _reference_dijkstra(src, g.succ, g.length)
            assert dist == ref_dist and pred == ref_pred, src
            ties += sum(1 for w in pred for u in g.edges
                        if u != pred[w] and w in g.succ.get(u, ()) and u in dist
                        and dist[u] + g.length[w] == dist[w])
    assert ties > 0  # the networks do have equally short alternatives


@pytest.mark.slow
def test_routes_are_the_same_draws(graphs):
    index = graphs[2]
    g = planning_graph(index)
    rng = np.random.default_rng(5)
    for _ in range(10):
        r = plan_route(index, rng, 150.0)
        ref_dist, ref_pred = _reference_dijkstra(r.edges[0], g.succ, g.length)
        path = [r.edges[-1]]
        while path[-1] != r.edges[0]:
            path.append(ref_pred[path[-1]])
        assert r.edges == path[::-1]
