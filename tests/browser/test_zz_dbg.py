import pytest
pytestmark = pytest.mark.browser
def test_dbg(map_page, api):
    mp = map_page
    m = api.get("/api/mosaics").json()[0]; idx = m["point"]
    pos = mp.js("rm.traverse.position(arg)", idx)
    mp.set_view(pos, 400)
    print(mp.js("rm.mosaics.drawn"), mp.js("rm.mosaics.stats()"), mp.js("rm.map.getSize()"), mp.js("rm.mosaics.canvas.width"))
    print(mp.js("[...rm.mosaics.images.entries()].map(([u,t]) => [u, t.state])"))
    print(mp.js("[...rm.mosaics.plans.plans.entries()].map(([k,p]) => [k, p.plan.tiles.length, p.version])"), mp.js("rm.mosaics.version"))
    mp.shot("dbg")
