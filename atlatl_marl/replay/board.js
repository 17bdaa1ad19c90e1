// The board of an Atlatl game in an <svg>, drawn from the data of
// atlatl_marl.replay.viewer.board_data (layout, style, units) and one frame at a time (see
// frame() there). Shared by the replay viewer and the live play page; it draws what
// render.rgb_array draws, from the same layout and style.
function AtlatlBoard(board, D) {
  "use strict";
  const S = D.style;
  const R = S.radius;
  const NS = board.namespaceURI;

  function rgb(c) { return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")"; }
  function el(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    (parent || board).appendChild(e);
    return e;
  }
  function points(c, offsets) {
    return offsets.map(function (o) { return (c[0] + o[0]) + "," + (c[1] + o[1]); }).join(" ");
  }

  // Static layer: background, terrain, the city rings (recoloured per frame).
  board.setAttribute("width", D.size[0]);
  board.setAttribute("height", D.size[1]);
  board.setAttribute("viewBox", "0 0 " + D.size[0] + " " + D.size[1]);
  el("rect", {x: 0, y: 0, width: D.size[0], height: D.size[1], fill: rgb(S.background)});
  const scene = el("g", {});
  D.centres.forEach(function (c, h) {
    const t = el("polygon", {points: points(c, D.corners), fill: rgb(S.terrain[D.terrain[h]]),
                             stroke: rgb(S.hex_edge), "stroke-width": 1}, scene);
    el("title", {}, t).textContent = D.hex_names[h] + " " + D.terrain_names[D.terrain[h]];
  });
  const rings = D.cities.map(function (h) {
    return el("polygon", {points: points(D.centres[h], D.ring), fill: "none",
                          "stroke-width": S.city_ring_width, "stroke-linejoin": "round"}, scene);
  });
  const statusText = el("text", {x: S.margin, y: S.header / 2, "font-size": S.status_font,
                                 "font-family": S.font_family, "dominant-baseline": "central",
                                 fill: rgb(S.text), style: "white-space: pre"}, scene);
  const layer = el("g", {}, scene);
  const marks = el("g", {}, scene);  // drawn over the units: what the page lets one click

  function drawUnit(u, hex, label, onMove) {
    const c = D.centres[hex], unit = D.units[u];
    const bw = S.box_half_w * R, bh = S.box_half_h * R, by = c[1] + S.box_dy * R;
    const l = c[0] - bw, t = by - bh, r = c[0] + bw, b = by + bh;
    const g = el("g", {"data-unit": u}, layer);
    el("title", {}, g).textContent = unit.name;
    // Pillow draws an outline inside the box; SVG centres the stroke on the edge.
    const w = onMove ? S.on_move_width : 1, inset = (w - 1) / 2;
    el("rect", {x: l + inset, y: t + inset, width: 2 * bw - 2 * inset, height: 2 * bh - 2 * inset,
                fill: rgb(S.faction[unit.faction]), stroke: rgb(onMove ? S.on_move : S.unit_edge),
                "stroke-width": w}, g);
    const sym = {stroke: rgb(S.symbol), "stroke-width": S.symbol_width, fill: "none"};
    if (unit.type === D.types.infantry || unit.type === D.types.mechinf) {
      el("line", Object.assign({x1: l, y1: t, x2: r, y2: b}, sym), g);
      el("line", Object.assign({x1: l, y1: b, x2: r, y2: t}, sym), g);
    }
    if (unit.type === D.types.armor || unit.type === D.types.mechinf) {
      el("ellipse", Object.assign({cx: c[0], cy: by, rx: S.ellipse_rx * bw, ry: S.ellipse_ry * bh}, sym), g);
    }
    if (unit.type === D.types.artillery) {
      el("circle", {cx: c[0], cy: by, r: S.dot * R, fill: rgb(S.symbol)}, g);
    }
    const text = el("text", {x: c[0], y: c[1] + S.label_dy * R, "font-size": S.label_font,
                             "font-family": S.font_family, "text-anchor": "middle",
                             "dominant-baseline": "central", fill: rgb(S.text)}, g);
    text.textContent = label;
  }

  function drawLine(line) {
    const a = D.centres[line.from_hex], b = D.centres[line.to_hex];
    if (line.kind === "fire") {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.fire),
                  "stroke-width": S.fire_width, class: "fire"}, layer);
      el("circle", {cx: b[0], cy: b[1], r: S.fire_ring * R, fill: "none", stroke: rgb(S.fire),
                    "stroke-width": S.fire_width}, layer);
    } else {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.move),
                  "stroke-width": S.move_width, class: "move"}, layer);
      el("circle", {cx: a[0], cy: a[1], r: S.move_dot * R, fill: rgb(S.move)}, layer);
    }
  }

  function clear(g) { while (g.firstChild) g.removeChild(g.firstChild); }

  return {
    // Draw one frame: units, city owners, the last decision's line, the status line.
    show: function (f) {
      clear(layer);
      clear(marks);
      rings.forEach(function (ring, k) {
        const owner = f.city_owner[k];
        ring.setAttribute("stroke", rgb(owner === D.neutral ? S.owner_neutral : S.faction[owner]));
      });
      f.unit_hex.forEach(function (hex, u) { if (hex >= 0) drawUnit(u, hex, f.unit_label[u], u === f.unit_on_move); });
      if (f.line) drawLine(f.line);
      statusText.textContent = f.status_text;
    },
    // A clickable hex over the board (a legal target), coloured by kind ("move" or "fire").
    mark: function (hex, kind, attrs) {
      const colour = kind === "fire" ? S.target_fire : S.target_move;
      return el("polygon", Object.assign({points: points(D.centres[hex], D.ring), fill: rgb(colour),
                                          "fill-opacity": 0.35, stroke: rgb(colour), "stroke-width": 2},
                                         attrs || {}), marks);
    },
  };
}
