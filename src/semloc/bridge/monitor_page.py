"""The single page that ``semloc monitor`` serves on localhost (no external assets).

It polls ``/api/state`` (MonitorClient.snapshot()) twice a second and shows a
fleet table (one row per robot: online/offline, room, scene, node) and, side
by side, one card per robot: the node posterior as labelled bars (node id,
class, room; P(s) and P(s^G), Fig. 7), rooms and scenes (P(S) / P(S^G) and
P0(ξ) / P(ξ|O), each with its own legend), the map drawn on its node
positions with the posterior (a schematic layout by room when the map has no
positions), stacked P(S) · scene · P(S^G) columns over time (Fig. 6), the
MAP node probability over time (Fig. 8) and the link rates as a table.
Bars and the map are SVG (their labels are text in the page), the time plots
canvas.
"""

PAGE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>semloc monitor</title>
<style>
 body{font-family:DejaVu Sans,Helvetica,Arial,sans-serif;margin:0;background:#f4f5f2;color:#222}
 header{background:#1f3b2c;color:#fff;padding:8px 16px;display:flex;gap:24px;align-items:baseline}
 header h1{font-size:18px;margin:0} header span{font-size:13px;opacity:.85}
 #fleet{margin:8px 10px 0;background:#fff;border-radius:6px;box-shadow:0 1px 3px #0002;padding:4px 10px}
 #fleet table{width:100%} #fleet td,#fleet th{text-align:left}
 #robots{display:grid;grid-template-columns:repeat(auto-fill,minmax(600px,1fr));gap:10px;margin:10px}
 .robot{background:#fff;padding:8px 12px;border-radius:6px;box-shadow:0 1px 3px #0002;min-width:0}
 .robot.offline{opacity:.55}
 .top{display:flex;flex-wrap:wrap;gap:14px;align-items:baseline}
 .top h2{margin:0;font-size:19px} .big{font-size:16px;font-weight:bold}
 .badge{padding:2px 8px;border-radius:10px;color:#fff;font-size:12px}
 .ok{background:#2e8b57}.stale{background:#d08c00}.gone,.unknown{background:#b22222}.waiting{background:#777}
 .grid{display:grid;grid-template-columns:1fr 1fr;gap:8px;margin-top:6px}
 .panel{min-width:0} .panel h3{font-size:12px;margin:3px 0;color:#444;font-weight:normal}
 canvas{width:100%;height:150px;background:#fcfcfa;border:1px solid #ddd}
 svg{width:100%;height:auto;background:#fcfcfa;border:1px solid #ddd;display:block;box-sizing:border-box}
 .scroll{max-height:300px;overflow-y:auto}
 table{border-collapse:collapse;font-size:12px} td,th{padding:1px 7px;text-align:right;border-bottom:1px solid #eee}
 th{text-align:left;color:#555;font-weight:normal} .err{color:#b22222} .health{font-size:12px;margin-top:6px}
 .legend{font-size:11px;color:#333;display:flex;gap:12px;flex-wrap:wrap;margin:2px 0}
 .legend i{display:inline-block;width:10px;height:10px;margin-right:4px;vertical-align:-1px}
 #none{margin:40px;font-size:18px;color:#666}
</style></head><body>
<header><h1>semloc monitor</h1><span id="clock">connecting…</span><span id="count"></span></header>
<div id="fleet"><table><thead><tr><th>robot</th><th>state</th><th>room</th><th>scene</th><th>node</th>
 <th>P(s<sup>G</sup>)</th><th>age s</th><th>pose Hz</th><th>came back</th></tr></thead><tbody id="fleet-rows"></tbody></table></div>
<div id="robots"><div id="none">Waiting for robots (liveliness <code>semloc/*/alive</code>)…</div></div>
<script>
const LIGHT="#9fd89f", DARK="#1e7b34", SC0="#a9c4e0", SC1="#2b5d8f";
const SCENE_COLORS={laboratory:"#2ca02c",lab:"#2ca02c",garage:"#e6c300",classroom:"#1f77b4"};
const PALETTE=["#2ca02c","#e6c300","#1f77b4","#d62728","#9467bd","#8c564b","#e377c2","#7f7f7f","#17becf","#bcbd22"];
function sceneColor(name,i){return SCENE_COLORS[name]||PALETTE[i%PALETTE.length];}
function esc(s){return String(s==null?"–":s).replace(/[&<>"]/g,c=>({"&":"&amp;","<":"&lt;",">":"&gt;",'"':"&quot;"}[c]));}
function fmt(x,d=3){return x==null?"–":Number(x).toFixed(d);}
function supColors(r){ // colour of each supernode: the colour of its scene label
  const ids=(r.supernodes||{}).ids||[], scenes=r.scenes||[], labels=r.labels||[];
  return ids.map((id,i)=>{const lab=labels[i]||(scenes.includes(id)?id:null)||(r.pose&&r.pose.supernode===id?r.pose.scene_label:null);
    const k=lab?scenes.indexOf(lab):-1; return lab?sceneColor(lab,k<0?i:k):PALETTE[(i+3)%PALETTE.length];});}
function legend(items){return `<div class="legend">${items.map(([c,t])=>`<span><i style="background:${c}"></i>${t}</span>`).join("")}</div>`;}
// horizontal paired bars, one row per entry, labels as SVG text
function pairBars(rows,a,b,cols,cls){const W=300,RH=14,L=132,H=rows.length*RH+18;
  const vmax=Math.max(0.05,...a,...(b||[0]));const sx=v=>(W-L-30)*v/vmax;let s="";
  rows.forEach((lab,i)=>{const y=4+i*RH;
    s+=`<text class="${cls}" x="${L-4}" y="${y+10}" text-anchor="end" font-size="8.5">${esc(lab)}</text>`;
    s+=`<rect x="${L}" y="${y+1}" width="${sx(a[i]).toFixed(1)}" height="6" fill="${cols[0]}"/>`;
    if(b)s+=`<rect x="${L}" y="${y+7}" width="${sx(b[i]).toFixed(1)}" height="6" fill="${cols[1]}"/>`;
    s+=`<text x="${L+Math.max(sx(a[i]),b?sx(b[i]):0)+3}" y="${y+11}" font-size="9" fill="#555">${fmt(b?b[i]:a[i],2)}</text>`;});
  for(let k=0;k<=4;k++){const x=L+(W-L-30)*k/4;s+=`<line x1="${x}" y1="2" x2="${x}" y2="${H-14}" stroke="#eee"/>`+
    `<text x="${x}" y="${H-3}" font-size="9" fill="#777" text-anchor="middle">${(vmax*k/4).toFixed(2)}</text>`;}
  return `<svg viewBox="0 0 ${W} ${H}">${s}</svg>`;}
function nodeBars(r){const n=r.nodes;if(!n)return "";
  const rows=n.ids.map((id,i)=>`${id} · ${n.classes?n.classes[i]:"?"} · ${n.rooms?n.rooms[i]:"?"}`);
  return legend([[LIGHT,"P(s): HMM alone"],[DARK,"P(s<sup>G</sup>): with semantics"]])+
    `<div class="scroll">${pairBars(rows,n.p,n.p_g,[LIGHT,DARK],"bar-label node-label")}</div>`+
    (n.n>n.ids.length?`<div class="legend">${n.ids.length} most probable of ${n.n} nodes</div>`:"");}
function supBars(r){let h="";const sp=r.supernodes,sc=r.scene;
  if(sp)h+=legend([[LIGHT,"P(S): HMM alone"],[DARK,"P(S<sup>G</sup>): with semantics"]])+pairBars(sp.ids,sp.p,sp.p_g,[LIGHT,DARK],"bar-label room-label");
  if(sc)h+=legend([[SC0,"P<sub>0</sub>(ξ): scene classifier"],[SC1,"P(ξ|O): after reclassification"]])+pairBars(sc.names,sc.p0,sc.p,[SC0,SC1],"bar-label scene-label");
  return h;}
// the map: nodes at their positions (or laid out by room), coloured by P(s^G), rooms, edges
function mapSvg(r){const L=r.layout, F=r.node_full;if(!L)return '<div class="legend">no map yet</div>';
  const ids=L.node_ids,n=ids.length,rooms=L.supernode_ids||[],nsup=L.node_supernode||ids.map(()=>"");
  let pos=L.positions, ext=L.extents, schematic=false;
  if(!pos){schematic=true;pos=[];ext=[];const per={};nsup.forEach((s,i)=>{(per[s]=per[s]||[]).push(i);});
    const names=rooms.length?rooms:Object.keys(per);names.forEach((s,k)=>{const mem=per[s]||[],c=Math.max(1,Math.ceil(Math.sqrt(mem.length)));
      mem.forEach((i,j)=>{pos[i]=[k*(c+1.5)+(j%c)+0.5,Math.floor(j/c)+0.5];});
      ext[k]=[k*(c+1.5)-0.2,-0.2,k*(c+1.5)+c+0.2,Math.ceil(mem.length/c)+0.2];});}
  const xs=[],ys=[];pos.forEach(p=>{if(p){xs.push(p[0]);ys.push(p[1]);}});(ext||[]).forEach(e=>{if(e){xs.push(e[0],e[2]);ys.push(e[1],e[3]);}});
  const x0=Math.min(...xs),x1=Math.max(...xs),y0=Math.min(...ys),y1=Math.max(...ys);const W=300,pad=10;
  let k=(W-2*pad)/Math.max(1e-6,x1-x0);const H=Math.min(260,Math.max(80,(y1-y0)*k+2*pad));k=Math.min(k,(H-2*pad)/Math.max(1e-6,y1-y0));
  const X=x=>pad+(x-x0)*k, Y=y=>H-pad-(y-y0)*k; // y up, as in the map frame
  const cols=supColors(r),supIds=(r.supernodes||{}).ids||rooms;let s="";
  (ext||[]).forEach((e,m)=>{if(!e)return;const c=cols[supIds.indexOf(rooms[m])]||"#999";
    s+=`<rect class="room" x="${X(e[0]).toFixed(1)}" y="${Y(e[3]).toFixed(1)}" width="${((e[2]-e[0])*k).toFixed(1)}" height="${((e[3]-e[1])*k).toFixed(1)}" fill="${c}" fill-opacity="0.08" stroke="${c}"/>`+
      `<text x="${(X(e[0])+2).toFixed(1)}" y="${(Y(e[3])+9).toFixed(1)}" font-size="8" fill="#333">${esc(rooms[m])}${r.pose&&r.pose.supernode===rooms[m]?" ◀ here":""}</text>`;});
  const idx={};ids.forEach((id,i)=>idx[id]=i);
  if(!schematic)(L.edges||[]).forEach(([a,b])=>{const i=idx[a],j=idx[b];if(i==null||j==null||!pos[i]||!pos[j])return;
    s+=`<line x1="${X(pos[i][0]).toFixed(1)}" y1="${Y(pos[i][1]).toFixed(1)}" x2="${X(pos[j][0]).toFixed(1)}" y2="${Y(pos[j][1]).toFixed(1)}" stroke="#bbb" stroke-width="1"/>`;});
  const pg=F?(F.p_g||F.p):null,pmax=pg?Math.max(1e-9,...pg):1,mapNode=r.nodes?r.nodes.map_g||r.nodes.map:null;
  ids.forEach((id,i)=>{if(!pos[i])return;const q=pg?pg[i]/pmax:0,rad=2+5*Math.sqrt(q),cls=L.node_objects?L.node_objects[i]:"";
    s+=`<circle class="node-mark" data-node="${esc(id)}" cx="${X(pos[i][0]).toFixed(1)}" cy="${Y(pos[i][1]).toFixed(1)}" r="${rad.toFixed(1)}" fill="${DARK}" fill-opacity="${(0.12+0.88*q).toFixed(2)}" stroke="${id===mapNode?"#d62728":"#456"}" stroke-width="${id===mapNode?2.5:0.6}"><title>${esc(id)} · ${esc(cls)} · ${esc(nsup[i])}: P(s^G)=${pg?fmt(pg[i],3):"–"}</title></circle>`;});
  return `<svg class="map" viewBox="0 0 ${W} ${H.toFixed(0)}">${s}</svg>`+
    legend([[DARK,"node, area ∝ P(s<sup>G</sup>)"],["#d62728","MAP node"]])+(schematic?'<div class="legend">schematic layout by room: the map has no node positions</div>':`<div class="legend">frame ${esc(L.frame||"map")}</div>`);}
function ctx2(c){const d=window.devicePixelRatio||1,w=c.clientWidth,h=c.clientHeight;
  if(c.width!==w*d){c.width=w*d;c.height=h*d;} const g=c.getContext("2d");g.setTransform(d,0,0,d,0,0);g.clearRect(0,0,w,h);return [g,w,h];}
function axes(g,w,h,L,B,ymax,T=6){g.strokeStyle="#999";g.fillStyle="#555";g.font="10px sans-serif";g.beginPath();
  g.moveTo(L,T);g.lineTo(L,h-B);g.lineTo(w-4,h-B);g.stroke();
  for(let k=0;k<=4;k++){const v=ymax*k/4,y=h-B-(h-B-T)*k/4;g.fillText(v.toFixed(2),2,y+3);
    g.strokeStyle="#eee";g.beginPath();g.moveTo(L+1,y);g.lineTo(w-4,y);g.stroke();}}
function stackedPlot(c,r){const [g,w,h]=ctx2(c);const L=34,B=18;const hist=r.sup_history||[];if(!hist.length)return;
  axes(g,w,h,L,B,1,20);const cols=supColors(r),scenes=r.scenes||[];const n=hist.length,gw=(w-L-8)/n,H=h-B-20;
  hist.forEach((e,t)=>{const [st,p,pg,sc]=e;const series=[[p,cols],[sc,(sc||[]).map((_,k)=>sceneColor(scenes[k],k))],[pg,cols]];
    series.forEach(([v,cc],j)=>{if(!v)return;let y=h-B;const x=L+2+t*gw+j*gw/3.3;
      v.forEach((q,k)=>{const hh=H*q;g.fillStyle=cc[k];g.fillRect(x,y-hh,gw/3.6,hh);y-=hh;});});
    if(t%Math.ceil(n/8)===0){g.fillStyle="#333";g.fillText(st.toFixed(1),L+2+t*gw,h-5);}});
  let x=L+4;((r.supernodes||{}).ids||[]).forEach((id,i)=>{g.fillStyle=cols[i];g.fillRect(x,3,10,10);g.fillStyle="#333";g.fillText(id,x+13,12);x+=13+g.measureText(id).width+10;});}
function linePlot(c,hist){const [g,w,h]=ctx2(c);const L=34,B=18;if(!hist.length)return;axes(g,w,h,L,B,1);
  const t0=hist[0][0],t1=Math.max(hist[hist.length-1][0],t0+1e-6),H=h-B-6,X=t=>L+2+(w-L-10)*(t-t0)/(t1-t0);
  [[1,LIGHT,"without semantics"],[2,DARK,"with semantics"]].forEach(([j,col,name],k)=>{g.strokeStyle=col;g.lineWidth=2;g.beginPath();
    hist.forEach((e,i)=>{const x=X(e[0]),y=h-B-H*e[j];i?g.lineTo(x,y):g.moveTo(x,y);});g.stroke();
    g.fillStyle="rgba(255,255,255,0.85)";g.fillRect(w-154,6+k*14,150,14);
    g.fillStyle=col;g.fillRect(w-150,8+k*14,10,10);g.fillStyle="#333";g.fillText(name,w-136,17+k*14);});
  g.lineWidth=1;g.fillStyle="#333";g.fillText("t="+t0.toFixed(1)+" s",L+4,h-5);g.fillText("t="+t1.toFixed(1)+" s",w-60,h-5);}
function ratesTable(r){const st=r.status||{},pub=st.publish_rates||{},topics=Object.keys(r.rates);
  let h=`<table class="rates"><tr><th>topic</th><th>rx Hz</th><th>robot sends Hz</th><th>received</th><th>gaps</th></tr>`;
  topics.forEach(t=>{h+=`<tr><th>${esc(t)}</th><td>${fmt(r.rates[t],1)}</td><td>${fmt(pub[t],1)}</td><td>${(r.received||{})[t]||0}</td><td>${(r.gaps||{})[t]||0}</td></tr>`;});
  h+=`</table>`;const pr=st.rates||{};const keys=Object.keys(pr);
  if(keys.length)h+=`<table class="pipeline-rates"><tr><th>robot's own rates</th>${keys.map(k=>`<th>${esc(k)}</th>`).join("")}</tr><tr><th>Hz</th>${keys.map(k=>`<td>${fmt(pr[k],1)}</td>`).join("")}</tr></table>`;
  return h;}
function card(r){let el=document.getElementById("robot-"+r.name);
  if(!el){el=document.createElement("div");el.className="robot";el.id="robot-"+r.name;el.innerHTML=`
   <div class="top"><h2>${esc(r.name)}</h2><span class="badge link"></span><span>room <span class="big room"></span></span>
   <span>scene <span class="big scene"></span></span><span>node <span class="big node"></span></span><span class="flags"></span></div>
   <div class="grid">
    <div class="panel"><h3>Node posterior P(s) and P(s<sup>G</sup>), node · class · room (Fig. 7)</h3><div class="p-nodes"></div></div>
    <div class="panel"><h3>Rooms P(S), P(S<sup>G</sup>) and scene P<sub>0</sub>(ξ), P(ξ|O)</h3><div class="p-sup"></div></div>
    <div class="panel"><h3>Map with P(s<sup>G</sup>)</h3><div class="p-map"></div></div>
    <div class="panel"><h3>Stacked P(S) · scene · P(S<sup>G</sup>) over time (Fig. 6)</h3><canvas class="c-stack"></canvas>
     <h3>Probability of the MAP node over time (Fig. 8)</h3><canvas class="c-map"></canvas></div>
   </div><div class="health"></div>`;
   const none=document.getElementById("none");if(none)none.remove();document.getElementById("robots").appendChild(el);}
  return el;}
function fleetRows(s){document.getElementById("fleet-rows").innerHTML=s.robots.map(r=>{const p=r.pose||{};
  return `<tr class="fleet-row" data-robot="${esc(r.name)}"><th>${esc(r.name)}</th><td><span class="badge ${r.online?"ok":"gone"}">${r.online?"online":"offline"}</span></td>
   <td>${esc(p.supernode)}</td><td>${esc(p.scene_label||(r.scene?r.scene.best:null))}</td><td>${esc(p.node)}</td><td>${fmt(p.p_node,2)}</td>
   <td>${fmt(r.age,1)}</td><td>${fmt(r.rates.pose,1)}</td><td>${r.comebacks}</td></tr>`;}).join("");}
function render(s){document.getElementById("clock").textContent=new Date(s.time*1000).toLocaleTimeString();
  document.getElementById("count").textContent=s.robots.length+" robot(s), "+s.robots.filter(r=>r.online).length+" online";
  fleetRows(s);
  for(const r of s.robots){const el=card(r);const q=k=>el.querySelector(k);el.classList.toggle("offline",!r.online);
    el.dataset.top=el.offsetTop;el.dataset.left=el.offsetLeft; // where the card sits (cards side by side share a top)
    q(".link").textContent=r.online?r.link:"offline";q(".link").className="badge link "+r.link;
    q(".room").textContent=r.pose?r.pose.supernode:"–";
    q(".scene").textContent=r.pose&&r.pose.scene_label?r.pose.scene_label:(r.scene?r.scene.best+" (est.)":"–");
    q(".node").textContent=r.pose?`${r.pose.node} (${fmt(r.pose.p_node,2)})`:"–";
    q(".flags").innerHTML=(r.pose&&r.pose.lost?'<span class="badge gone">LOST</span> ':'')+(r.pose&&r.pose.tie?'<span class="badge stale">tie</span>':'');
    q(".p-nodes").innerHTML=nodeBars(r);q(".p-sup").innerHTML=supBars(r);q(".p-map").innerHTML=mapSvg(r);
    stackedPlot(q(".c-stack"),r);linePlot(q(".c-map"),r.history||[]);
    const st=r.status||{},tele=st.teleop||{};
    q(".health").innerHTML=ratesTable(r)+`<div>age ${fmt(r.age,2)} s · rejected: ${Object.entries(r.rejected||{}).map(([k,v])=>esc(k)+" "+v).join(", ")||"none"}
     · not from the robot: ${(r.ignored||{}).foreign||0} · driver: ${esc(tele.driver)} · cmd_vel: ${esc((tele.cmd_vel||[]).map(x=>fmt(x,2)).join(", "))}
     ${tele.mark?`· room mark: <span class="room-mark">${esc(tele.mark[0]||"(none)")}${tele.mark[1]?" ("+esc(tele.mark[1])+")":""}</span>`:""}
     ${r.map_version?`· map version <span class="map-version">${r.map_version}</span> (${(r.layout||{node_ids:[]}).node_ids.length} nodes)`:""}
     ${r.map_error?`· <span class="err">map: ${esc(r.map_error)}</span>`:""}${st.last_error?`· <span class="err">last error: ${esc(st.last_error)}</span>`:""}</div>`;}}
async function tick(){try{const res=await fetch("/api/state",{cache:"no-store"});render(await res.json());}
  catch(e){document.getElementById("clock").textContent="monitor not reachable: "+e;}}
tick();setInterval(tick,500);
</script></body></html>
"""
